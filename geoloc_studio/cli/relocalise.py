"""`geoloc-studio relocalise PROJECT --segment ID --drive NAME`: check a segment's map pack against another drive."""

from __future__ import annotations

import argparse
import json

from geoloc_studio.cli import argtypes
from geoloc_studio.cli.options import add_geoid_option, percent_printer


def register(subparsers: argparse._SubParsersAction) -> None:
    r = subparsers.add_parser("relocalise", help="relocalise a drive's frames against a segment's map pack",
                              description="SIFT -> matches with the map pack tiles near the prior -> PnP RANSAC "
                                          "(pycolmap); between SIFT frames, the last frame's map points "
                                          "tracked by optical flow; errors against the drive's reference "
                                          "(<drive>.gt.csv) when there is one.")
    r.add_argument("project", metavar="PROJECT")
    r.add_argument("--segment", metavar="ID", required=True)
    r.add_argument("--drive", metavar="NAME", required=True)
    add_geoid_option(r)
    r.add_argument("--reference", metavar="CSV", help="reference poses (t_s,x_m,y_m,z_m,...)")
    r.add_argument("--every", type=argtypes.positive_int, default=1, metavar="N", help="use every N-th frame (default 1)")
    r.add_argument("--track-every", type=argtypes.int_range(0), default=None, metavar="N",
                   help="SIFT on every N-th frame, the frames between placed by tracking the last frame's map points "
                        "(default 3; 0 or 1: SIFT on every frame)")
    r.add_argument("--json", action="store_true",
                   help="print the per-frame results and summary as JSON on stdout (progress stays on stderr)")
    r.add_argument("--quiet", action="store_true", help="no progress lines")
    r.set_defaults(func=run)


def run(args) -> int:
    from geoloc_studio.mapping.relocalise import RelocConfig, relocalise_project, run_path
    from geoloc_studio.project import Project

    project = Project.load(args.project)
    show = percent_printer(args.quiet)
    config = RelocConfig() if args.track_every is None else RelocConfig(track_every=args.track_every)
    out = relocalise_project(project, args.segment, args.drive, args.reference, args.every, args.geoid_height_m,
                             config=config, progress=show)
    s = out["summary"]
    if args.json:
        print(json.dumps(out, indent=1, allow_nan=False))
    else:
        steps = ", ".join(f"{k} {v:.0f}" for k, v in (s.get("ms_by_step") or {}).items())
        print(f"{args.segment} <- drive {args.drive}: {s['succeeded']}/{s['frames']} frames relocalised "
              f"({s['success_rate']:.1%}), {s['mean_ms']:.0f} ms per frame" + (f" ({steps})" if steps else ""))
        how = s.get("placed_by") or {}
        if how.get("tracked"):
            print(f"  placed by SIFT matches with the map: {how.get('sift', 0)} frames; by tracking the previous "
                  f"frame's map points (optical flow, then PnP against the same map points): {how['tracked']}")
        if s.get("rejected"):
            why = {"inliers": "too few inliers", "uncertain": "pose sigma over the limit",
                   "motion": "off the drive's motion", "gnss": "off a good GNSS fix"}
            print("  poses rejected (not counted as relocalised): "
                  + ", ".join(f"{n} {why.get(k, k)}" for k, n in s["rejected"].items()))
        if out["reference"] and s["median_error_m"] is not None:
            print(f"  error vs {out['reference']}: median {s['median_error_m']:.3f} m, 95th percentile "
                  f"{s['p95_error_m']:.3f} m (horizontal median {s['median_error_h_m']:.3f} m)")
        elif out["reference"]:
            print(f"  error vs {out['reference']}: no relocalised frame has a reference pose")
        print(f"  compared against: {out['compared_against']}")
        u = out.get("map_uncertainty")
        if u:
            print(f"  the map itself at these frames (1 sigma): along {u['sigma_along_m_median']:.3f} m, across "
                  f"{u['sigma_across_m_median']:.3f} m (median); along-track on SfM alone at "
                  f"{u['along_sfm_only_share']:.0%} of them"
                  + ("; backed by " + ", ".join(f"{b} {v:.0%}" for b, v in u["along_backed_by_share"].items() if v)
                     if u.get("along_backed_by_share") else ""))
        print(f"  saved {project.relative(run_path(project, args.segment, args.drive))}")
    return 0 if s["success_rate"] > 0 else 1
