"""The `geoloc-studio` command: a table of sub-commands, one module per command.

Each command lives in ``geoloc_studio/cli/<command>.py`` (dashes become underscores: `build-map`
is ``build_map.py``) and exposes two functions:

- ``register(subparsers)`` adds the command's parser with ``subparsers.add_parser("<command>", ...)``
  and sets ``func=run`` (a group such as `drive` adds its own sub-commands, each with a ``func``);
- ``run(args) -> int`` does the work and returns the exit code. It imports its domain code
  inside the function, so that ``geoloc-studio --help`` never loads pycolmap, open3d or Textual.

To add a command, write its module and add its name to ``COMMAND_NAMES`` below, in the order of
``--help``. Plugin packages add commands without touching this
file, through the ``geoloc_studio.commands`` entry-point group (see ``geoloc_studio.plugins``).

Exit codes: 0 success, 1 a problem with the user's input (``GeolocError``), 2 bad usage
(``UsageError``, argparse errors, unknown command), 130 interrupted.
"""

from __future__ import annotations

import argparse
import difflib
import importlib
import os
import sys
from pathlib import Path
from types import ModuleType

from geoloc_studio import __version__
from geoloc_studio.errors import GeolocError, UsageError, printable

# Kept importable from here for command modules written against the first layout.
__all__ = ["COMMANDS", "UsageError", "build_parser", "command_table", "main"]  # noqa: F822 - COMMANDS: __getattr__

# The built-in commands in the order of --help; each is ``geoloc_studio.cli.<name>`` (dashes as
# underscores), imported when the parser is built: `geoloc-studio open` imports only its own
# module (the others and the plugins' metadata cost the app ~0.07 s before its first frame).
COMMAND_NAMES = ("new", "check", "horizon", "satellites", "glonass-slots", "forecast", "drive", "build-map",
                 "relocalise", "export", "import-bundle", "qa", "open", "demo", "forecast-network",
                 "availability-map", "plugins", "view")


def command_module(name: str) -> ModuleType:
    return importlib.import_module(f"geoloc_studio.cli.{name.replace('-', '_')}")


def builtin_commands() -> dict[str, ModuleType]:
    """The built-in commands, {name: module}, in the order of --help (imports every one)."""
    return {n: command_module(n) for n in COMMAND_NAMES}


def __getattr__(name: str):
    if name == "COMMANDS":
        return builtin_commands()
    raise AttributeError(name)


def command_table() -> dict[str, ModuleType]:
    """Every command: the built-in ones, then those installed plugins add (a plugin cannot replace one)."""
    from geoloc_studio.plugins import load_commands

    builtin = builtin_commands()
    plugins = {name: module for name, module in load_commands().items() if name not in builtin}
    return {**builtin, **plugins}


def build_parser(table: dict[str, ModuleType] | None = None) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="geoloc-studio",
        description="Forecast GNSS along a route, build visual maps where it fails, check and export them.",
    )
    parser.add_argument("--version", action="version", version=f"geoloc-studio {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for module in (command_table() if table is None else table).values():
        module.register(subparsers)
    return parser


def _unknown_command(word: str, names: list[str]) -> str:
    close = difflib.get_close_matches(word, names, n=3, cutoff=0.6)
    hint = f"did you mean {' or '.join(repr(c) for c in close)}?" if close else f"commands: {', '.join(names)}"
    return f"geoloc-studio: {word!r} is neither a command nor an existing project folder; {hint}"


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["open"]:
        # The app's own path: a plugin cannot replace a built-in command, so no other is needed.
        table = {"open": command_module("open")}
    else:
        table = command_table()
    names = list(table)
    parser = build_parser(table)
    if argv and not argv[0].startswith("-") and argv[0] not in names:
        # `geoloc-studio PROJECT` is short for `geoloc-studio open PROJECT`, but only for a path that
        # exists: a mistyped command must not be reported as a missing project.
        if not Path(argv[0]).exists():
            print(_unknown_command(argv[0], names), file=sys.stderr)
            return 2
        argv = ["open", *argv]
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:
        if exc.code in (0, None):  # --help, --version: argparse's own exit
            raise
        # a usage error (argparse has printed it, e.g. from a cli.argtypes check): its exit code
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
        except BrokenPipeError:
            # The reader of `-o -` left (`| head`): stop quietly, as cat does. Point stdout at
            # /dev/null so the interpreter's own flush at exit does not raise again.
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
            return 141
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
