"""`geoloc-studio view PROJECT`: the browser 3D viewer (viser), or a headless screenshot of it."""

from __future__ import annotations

import argparse
import re


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("view", help="show map packs, keyframes, QA poses, route modes, DSM and sky rays in a browser (viser)")
    p.add_argument("project", help="project folder or project.toml")
    p.add_argument("--segment", action="append", metavar="ID", help="show only this segment (repeatable; default all)")
    p.add_argument("--host", default="127.0.0.1",
                   help="address to listen on (default 127.0.0.1: this machine only; 0.0.0.0 shares the map with the network)")
    p.add_argument("--port", type=int, default=8080, help="port (default 8080; 0 picks a free one)")
    p.add_argument("--point-budget", type=int, default=None, metavar="N",
                   help="most map points drawn at once (default 2,000,000; nearest tiles densest)")
    p.add_argument("--colour-by", choices=["rgb", "tile", "observations", "height"], default="rgb",
                   help="map point colours (default rgb)")
    p.add_argument("--sky-at", type=float, metavar="CHAINAGE_M",
                   help="show the satellite rays at this route chainage (default: off while map points are shown)")
    p.add_argument("--epoch", metavar="UTC", help="forecast epoch of the sky rays, e.g. 2022-02-04T08:00Z (nearest one)")
    p.add_argument("--surface", action="store_true", help="show the DSM surface around the shown segments")
    p.add_argument("--screenshot", metavar="OUT.png", help="draw the scene in headless Chromium, write a PNG and exit")
    p.add_argument("--size", default="1600x1000", metavar="WxH", help="screenshot size in pixels (default 1600x1000)")
    p.set_defaults(func=run)


def _size(text: str) -> tuple[int, int]:
    from geoloc_studio.errors import UsageError

    m = re.fullmatch(r"(\d+)x(\d+)", text.strip())
    if not m or not (200 <= int(m.group(1)) <= 8000 and 200 <= int(m.group(2)) <= 8000):
        raise UsageError(f"--size {text!r}: expected WIDTHxHEIGHT in pixels, each 200..8000, e.g. 1600x1000")
    return int(m.group(1)), int(m.group(2))


def run(args) -> int:
    import sys
    import time

    from geoloc_studio.errors import UsageError
    from geoloc_studio.project import Project
    from geoloc_studio.viewer.launch import open_viewer, screenshot
    from geoloc_studio.viewer.server import DEFAULT_POINT_BUDGET, ViewState, free_port

    size = _size(args.size)
    if not 0 <= args.port <= 65535:
        raise UsageError(f"--port {args.port}: must be 0..65535")
    if args.point_budget is not None and args.point_budget < 1:
        raise UsageError(f"--point-budget {args.point_budget}: must be at least 1")
    if args.epoch is not None:
        from geoloc_studio.errors import InputError
        from geoloc_studio.viewer.sky import parse_epoch

        try:
            parse_epoch(args.epoch)
        except InputError as exc:
            raise UsageError(f"--epoch: {exc}") from None
    project = Project.load(args.project)
    # a busy port is said before the forecast and the scene are made, not a minute later
    port = free_port(args.host, args.port)
    if args.host not in ("127.0.0.1", "localhost", "::1"):
        print(f"warning: listening on {args.host}: anyone who can reach this machine on port {port} can read "
              f"the map", file=sys.stderr)
    state = ViewState(colour_by=args.colour_by, point_budget=args.point_budget or DEFAULT_POINT_BUDGET,
                      sky=True if (args.sky_at is not None or args.epoch) else None, sky_chainage_m=args.sky_at,
                      sky_epoch_utc=args.epoch, surface=args.surface)
    viewer = open_viewer(project, args.segment, args.host, port, state=state)
    try:
        sc = viewer.scene
        print(f"{sc.name}: {len(sc.packs)} map pack(s), {viewer.drawn_points:,} of {sc.point_count:,} points drawn, "
              f"{len(sc.qa)} QA run(s), {len(sc.warnings)} warning(s)")
        for note in sc.notes:
            print(f"  {note}")
        if args.screenshot:
            out = screenshot(viewer, args.screenshot, size)
            print(f"screenshot: {out} ({size[0]}x{size[1]})")
            return 0
        print(f"viewer: {viewer.url}  (ctrl+c stops it)", flush=True)
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        print("viewer stopped")
        return 0
    finally:
        viewer.close()
