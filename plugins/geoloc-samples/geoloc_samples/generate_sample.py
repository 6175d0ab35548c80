"""`geoloc-studio drive generate-sample [PROJECT]`: render the sample drives of a sample project.

Registered as ``drive.generate-sample`` in the ``geoloc_studio.commands`` entry-point group, so the
command exists exactly when this plugin is installed. The generator is imported inside `run`.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from geoloc_samples import DRIVE_NAMES
from geoloc_studio.cli import argtypes


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("generate-sample",
                              help="render the sample drives of a sample project (mapping, qa, Foxglove clip)",
                              description="Renders camera frames over every visual segment (+ margin) and GNSS/IMU "
                                          "over the whole route, writes PROJECT/drives/*.mcap and registers them. "
                                          "Deterministic; takes a while (~0.5 s a frame on 2 cores).")
    p.add_argument("project", nargs="?", default="sample_projects/urban_canyon",
                   help="default: sample_projects/urban_canyon")
    p.add_argument("--only", nargs="+", choices=DRIVE_NAMES, help="drives to (re)generate")
    p.add_argument("--frame-margin-m", type=argtypes.non_negative_float, default=60.0,
                   help="frames this far beyond each visual segment (default 60)")
    p.add_argument("--workers", type=argtypes.positive_int, default=2, help="render processes (default 2)")
    p.add_argument("--quick", action="store_true", help="only the first tenth of each frame window")
    p.add_argument("--segment", nargs="+", metavar="ID",
                   help="frames only around these visual segments, and (without --only) only the mapping and qa "
                        "drives: the quickest way to a first map (e.g. --segment seg-002)")
    p.add_argument("--qa-every", type=argtypes.positive_int, metavar="N",
                   help="qa frames at every N-th camera epoch of 10 Hz (default 3 with --segment: enough to "
                        "relocalise for a first look; else 1)")
    p.set_defaults(func=run)


def run(args) -> int:
    import sys
    import time

    from geoloc_samples.drives import format_summary, generate


    def progress(frac: float, msg: str) -> None:
        print(f"[{frac * 100:5.1f}%] {msg}", file=sys.stderr, flush=True)

    t0 = time.perf_counter()
    for s in generate(Path(args.project), args.quick, args.frame_margin_m, progress, args.only, args.workers,
                      segment_ids=args.segment, qa_every=args.qa_every):
        print(format_summary(s))
    print(f"generated in {time.perf_counter() - t0:.0f} s")
    return 0


def missing_drive_hint(project_root: Path, drive_name: str) -> str | None:
    """The ``geoloc_studio.drive_hints`` entry: how to get back a sample drive whose file is missing."""
    if drive_name not in DRIVE_NAMES:
        return None
    rel = os.path.relpath(project_root)
    shown = rel if not rel.startswith("..") else str(project_root)
    return f"generate it: geoloc-studio drive generate-sample {shown} --only {drive_name}"
