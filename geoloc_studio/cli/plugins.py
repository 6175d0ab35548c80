"""`geoloc-studio plugins`: the installed plugins by entry-point group, read from package metadata."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("plugins", help="list the installed plugins (without importing them)")
    p.add_argument("--check", action="store_true",
                   help="also import every plugin and report the ones that fail to load")
    p.set_defaults(func=run)


def run(args) -> int:
    import sys

    from geoloc_studio import plugins

    listing = plugins.installed()
    broken = {(p.group, p.name): p for p in plugins.check()} if args.check else {}
    total = 0
    for group, entries in listing.items():
        print(f"{group}: {len(entries) or 'none'}")
        for e in entries:
            total += 1
            status = f"  BROKEN: {broken[(group, e.name)].error}" if (group, e.name) in broken else ""
            print(f"  {e.name:16s} {e.value:44s} {e.distribution} {e.version}{status}")
    print(f"{total} plugin(s) in {len(listing)} groups" + (f", {len(broken)} broken" if args.check else
                                                            " (not imported; --check loads them)"))
    for p in broken.values():
        print(f"warning: plugin {p.name!r} ({p.distribution}, {p.group}) fails to load and is skipped: {p.error}",
              file=sys.stderr)
    return 1 if broken else 0
