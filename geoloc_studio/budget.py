"""Resource budgets: what a computation will allocate, checked against the memory this machine
has free *before* the allocation, and how long it will run, checked against ``--max-hours``
before it starts, so that no input (a one-second step over a century, a millimetre sample
spacing, a 0.01 deg azimuth step) can make the tool take the machine down or run for days."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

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


# Time. Every long command counts its work units from the input sizes and multiplies them by a
# per-unit cost measured on this project's own kernels (benchmarks/bench_budget.py prints the
# costs it measures next to these constants; they were taken on the 2 shared cores of the
# development machine at a load of ~7, so a quiet machine runs faster than estimated).

#: What a command may plan to spend unless ``--max-hours`` says otherwise: a working day.
DEFAULT_MAX_HOURS = 8.0
#: Estimates at least this long are printed before the work starts.
ANNOUNCE_S = 60.0


@dataclass(frozen=True)
class Cost:
    """Seconds per work unit of one kernel, and where the number was measured."""

    seconds: float
    unit: str
    source: str


#: ``horizon_masks``: one DSM cell crossed by one ray (numba, both cores).
RAY_CELL = Cost(5.3e-9, "ray-cell step", "benchmarks/bench_budget.py, horizon masks of the sample route")
#: ``visible_and_dop``: one satellite tested against one sample's mask at one epoch, DOPs included.
SKY_TEST = Cost(2.3e-7, "sample-epoch-satellite", "benchmarks/bench_budget.py, visibility of the sample route")
#: ``satellite_ecef_m``: one SGP4 propagation and TEME->ITRS rotation.
SGP4 = Cost(7.0e-6, "satellite-epoch", "benchmarks/bench_budget.py, SGP4 of the sample's element sets")
#: ``geoloc-studio satellites`` as a whole: SGP4, az/el at one place and the CSV rows.
SATELLITES_ROW = Cost(1.2e-5, "satellite-epoch", "benchmarks/bench_budget.py, the satellites command over 7 days")
#: One dask task worker of ``forecast-network``/``availability-map`` with directions shared per
#: 1 km cell: directions + visibility 0.74 ms per 5 m sample at 289 epochs x 134 satellites
#: (benchmarks/bench_scale.py, Helsinki, on a loaded machine); the horizon is priced by RAY_CELL.
TASK_SKY_TEST = Cost(2.0e-8, "sample-epoch-satellite", "benchmarks/bench_scale.py, shared-direction visibility")
#: A map build: keyframes, SIFT, matching, georeferencing and cleanup grow with the keyframes...
KEYFRAME = Cost(0.887, "keyframe", "docs/mapping.md seg-002 on session 5's main: 330 s of stages besides the "
                "incremental mapping for 372 keyframes")
#: ... and incremental mapping with their square (its bundle adjustments grow with the model).
#: (session 4's mapper, the default again since session 8: session 5's was 2.4x faster but bent a narrow canyon)
KEYFRAME_PAIR = Cost(1.52e-3, "keyframe^2", "docs/mapping.md seg-002 on session 4's main: incremental mapping "
                     "211 s for 372 keyframes")


@dataclass
class Work:
    """Work units of each kernel a command will run, shared by ``workers`` parallel processes."""

    parts: list[tuple[float, Cost]]
    workers: int = 1

    @property
    def seconds(self) -> float:
        return sum(n * c.seconds for n, c in self.parts) / max(1, self.workers)

    def describe(self) -> str:
        """The parts that make up at least a tenth of the time, with their measured costs."""
        total = sum(n * c.seconds for n, c in self.parts) or 1.0
        shown = [(n, c) for n, c in self.parts if n * c.seconds >= 0.1 * total] or self.parts[:1]
        text = " + ".join(f"{_count(n)} {c.unit}s at the measured {_duration_short(c.seconds)} each: {c.source}"
                          for n, c in shown)
        return text + (f", on {self.workers} workers" if self.workers > 1 else "")


def _count(n: float) -> str:
    if n < 1e6:
        return f"{n:,.0f}"
    mantissa, exponent = f"{n:.2e}".split("e")
    return f"{float(mantissa):g}e{int(exponent)}"


def _duration_short(seconds: float) -> str:
    for unit, scale in (("s", 1.0), ("ms", 1e-3), ("us", 1e-6), ("ns", 1e-9)):
        if seconds >= scale:
            return f"{seconds / scale:.3g} {unit}"
    return f"{seconds:.2g} s"


def duration(seconds: float) -> str:
    """``41 s``, ``12 min``, ``3.1 h``, ``4.2 days``."""
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.0f} min"
    if seconds < 3 * 86400:
        return f"{seconds / 3600:.1f} h"
    return f"{seconds / 86400:,.1f} days"


def require_time(work: Work, what: str, hint: str, max_hours: float = DEFAULT_MAX_HOURS, path=None,
                 note: Callable[[str], None] | None = None) -> float:
    """Refuse ``work`` estimated above ``max_hours`` with the numbers and the way out; tell
    ``note`` the estimate when it is long. Returns the estimate in seconds."""
    seconds = work.seconds
    if not math.isfinite(seconds) or seconds > max_hours * 3600:
        needed = math.ceil(seconds / 3600 * 1.2) if math.isfinite(seconds) else None
        way_out = f", or pass --max-hours {needed}" if needed is not None and needed <= 10 * 8760 else ""
        raise InputError(f"{what}: about {duration(seconds)} of work ({work.describe()}), more than --max-hours "
                         f"{max_hours:g}: {hint}{way_out}", path)
    if note is not None and seconds >= ANNOUNCE_S:
        note(f"{what}: about {duration(seconds)} of work estimated ({work.describe()})")
    return seconds


def forecast_work(n_samples: float, n_azimuths: float, ray_cells: float, n_epochs: float, n_satellites: float) -> Work:
    """The forecast of ``n_samples`` points (one process): rays of ``ray_cells`` DSM cells, then
    every satellite at every epoch against every sample's mask."""
    return Work([(n_samples * n_azimuths * ray_cells, RAY_CELL), (n_samples * n_epochs * n_satellites, SKY_TEST),
                 (n_epochs * n_satellites, SGP4)])


def task_forecast_work(n_samples: float, n_azimuths: float, ray_cells: float, n_epochs: float, n_satellites: float,
                       workers: int) -> Work:
    """The same forecast split into dask tasks over ``workers`` one-thread workers."""
    return Work([(n_samples * n_azimuths * ray_cells, RAY_CELL), (n_samples * n_epochs * n_satellites, TASK_SKY_TEST)],
                workers=workers)


def map_build_work(keyframes_per_segment: list[float]) -> Work:
    """Map builds of segments (one SfM model each) from their keyframe counts."""
    return Work([(sum(keyframes_per_segment), KEYFRAME), (sum(k * k for k in keyframes_per_segment), KEYFRAME_PAIR)])


def ray_cells(max_distance_m: float, cell_m: float, dsm_bounds) -> float:
    """DSM cells one horizon ray crosses at most: rays stop where the DSM ends, so never more
    than its diagonal."""
    left, bottom, right, top = dsm_bounds
    return min(max_distance_m, math.hypot(right - left, top - bottom)) / cell_m
