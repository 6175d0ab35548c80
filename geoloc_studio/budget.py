"""Resource budgets: what a computation will allocate, checked against the memory this machine
has free *before* the allocation, so that no input (a one-second step over a century, a
millimetre sample spacing) can make the tool take the machine down."""

from __future__ import annotations

from geoloc_studio.errors import InputError

#: Share of the currently available memory one command may plan to use.
USABLE_SHARE = 0.6


def available_bytes() -> int:
    """Memory the kernel says it can give without swapping (``MemAvailable``)."""
    try:
        with open("/proc/meminfo", encoding="ascii") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    import os

    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError):
        return 4 << 30


def _gb(n: float) -> str:
    return f"{n / 1e9:.1f} GB" if n >= 1e8 else f"{n / 1e6:.0f} MB"


def require_memory(needed_bytes: float, what: str, hint: str, path=None) -> None:
    """Raise :class:`InputError` ("24.0 GB needed, 18.0 GB free: use a larger step_s") when
    ``needed_bytes`` exceeds the usable share of the free memory."""
    free = available_bytes()
    if needed_bytes > USABLE_SHARE * free:
        raise InputError(f"{what}: {_gb(needed_bytes)} needed, {_gb(free)} free "
                         f"(at most {USABLE_SHARE:.0%} of it is used): {hint}", path)
