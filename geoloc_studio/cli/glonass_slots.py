"""`geoloc-studio glonass-slots`: the orbital slot (R01-R24) of each GLONASS element set, with the reason when none."""

from __future__ import annotations

import argparse

from geoloc_studio.cli.options import iso_utc


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("glonass-slots", help="the slot R01-R24 of each GLONASS satellite from its orbit "
                                                    "(ICD nominal constellation), or why it keeps its vehicle number")
    p.add_argument("elements", nargs="+", metavar="TLE", help="TLE/3LE or OMM files (other constellations are skipped)")
    p.add_argument("--at", type=iso_utc, default=None, metavar="ISO",
                   help="epoch of the comparison (default: the median epoch of the GLONASS element sets)")
    p.set_defaults(func=run)


def run(args) -> int:
    import numpy as np

    from geoloc_studio.errors import InputError
    from geoloc_studio.satellites import glonass_slots, load_elements, slot_label, vehicle_number

    sats, _ = load_elements(args.elements, strict=True)
    sats = [s for s in sats if s.constellation == "glonass"]
    if not sats:
        raise InputError(f"no GLONASS element sets in {', '.join(map(str, args.elements))}")
    fit = glonass_slots(sats, args.at)
    order = sorted(range(len(sats)), key=lambda k: (fit.slot[k] == 0, fit.slot[k], sats[k].name))
    print(f"{len(sats)} GLONASS satellites at {fit.epoch_utc:%Y-%m-%d %H:%M:%S} UTC; "
          f"{int((fit.slot > 0).sum())} in a slot")
    print(f"{'label':<6} {'vehicle':<7} {'name':<20} {'plane':>5} {'along_deg':>9} {'off_plane_deg':>13}  reason")
    for k in order:
        s = sats[k]
        vehicle = vehicle_number(s.name) or "?"
        label = slot_label(fit.slot[k]) if fit.slot[k] else f"R{vehicle}"
        plane = str(fit.plane[k]) if fit.plane[k] else "-"
        along = f"{fit.along_track_deg[k]:+.1f}" if np.isfinite(fit.along_track_deg[k]) else "-"
        off = f"{fit.off_plane_deg[k]:+.1f}" if np.isfinite(fit.off_plane_deg[k]) else "-"
        print(f"{label:<6} {vehicle:<7} {s.name[:20]:<20} {plane:>5} {along:>9} {off:>13}  {fit.reasons[k]}")
    return 0
