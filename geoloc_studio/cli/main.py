"""The `geoloc-studio` command: one sub-command per module in this package.

Each command module exposes ``register(subparsers)`` which adds its parser and sets
``func=run`` where ``run(args) -> int``. Command modules import their domain code inside
``run`` so that ``geoloc-studio --help`` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from geoloc_studio import __version__
from geoloc_studio.errors import GeolocError, printable

# Order is the order shown in --help.
COMMAND_MODULES = [
    "geoloc_studio.cli.cmd_project",
    "geoloc_studio.cli.cmd_horizon",
    "geoloc_studio.cli.cmd_satellites",
    "geoloc_studio.cli.cmd_forecast",
    "geoloc_studio.cli.cmd_drive",
    "geoloc_studio.cli.cmd_mapping",
    "geoloc_studio.cli.cmd_app",
]


class UsageError(Exception):
    """Bad command-line usage: exit code 2."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="geoloc-studio",
        description="Forecast GNSS along a route, build visual maps where it fails, check and export them.",
    )
    parser.add_argument("--version", action="version", version=f"geoloc-studio {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name == name:
                continue  # command not built yet
            raise
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    parser = build_parser()
    # `geoloc-studio PROJECT` is short for `geoloc-studio open PROJECT`.
    known = set(parser._subparsers._group_actions[0].choices) if parser._subparsers else set()
    if argv and not argv[0].startswith("-") and argv[0] not in known and "open" in known:
        argv = ["open", *argv]
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse has printed the usage error (or --help): its exit code, no exit here
        return exc.code if isinstance(exc.code, int) else 2
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    with _terminal_safe(args.command not in ("open", "demo")):
        try:
            return int(args.func(args) or 0)
        except UsageError as exc:
            print(f"geoloc-studio {args.command}: {printable(exc)}", file=sys.stderr)
            return 2
        except GeolocError as exc:
            print(f"error: {printable(exc)}", file=sys.stderr)
            return 1
        except MemoryError:
            print(f"error: geoloc-studio {args.command} ran out of memory; use coarser settings", file=sys.stderr)
            return 1
        except OSError as exc:  # the environment (permissions, a full disk, a vanished file), not a bug
            where = f"{exc.filename}: " if exc.filename else ""
            print(f"error: {printable(where)}{printable(exc.strerror or exc)}", file=sys.stderr)
            return 1
        except KeyboardInterrupt:
            print("interrupted", file=sys.stderr)
            return 130


class _PrintableStream:
    """A text stream that drops control characters before they reach a terminal."""

    def __init__(self, stream):
        self._stream = stream

    def write(self, text: str) -> int:
        self._stream.write(printable(text))
        return len(text)

    def __getattr__(self, name):
        return getattr(self._stream, name)


class _terminal_safe:
    """While active, stdout/stderr that are terminals get text from inputs without control characters
    (a project name or a topic name cannot set the title or clear the screen); pipes stay byte-exact."""

    def __init__(self, active: bool):
        self.active = active
        self.saved = None

    def __enter__(self):
        if self.active:
            self.saved = sys.stdout, sys.stderr
            if sys.stdout.isatty():
                sys.stdout = _PrintableStream(sys.stdout)
            if sys.stderr.isatty():
                sys.stderr = _PrintableStream(sys.stderr)
        return self

    def __exit__(self, *exc):
        if self.saved is not None:
            sys.stdout, sys.stderr = self.saved


if __name__ == "__main__":
    sys.exit(main())
