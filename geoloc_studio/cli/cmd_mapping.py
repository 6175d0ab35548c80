"""`geoloc-studio build-map` and `geoloc-studio relocalise`: visual maps of the GNSS-denied
segments, and their check against another drive."""

from __future__ import annotations

import argparse
import json
import sys

from geoloc_studio.cli import argtypes


def register(subparsers) -> None:
    b = subparsers.add_parser("build-map", help="build the visual map pack of a segment from a drive",
                              description="Keyframes -> SfM (pycolmap) -> georeferencing -> cleanup -> map pack "
                                          "in PROJECT/maps/<segment>. Resumes where an earlier run stopped.")
    b.add_argument("project", metavar="PROJECT")
    which = b.add_mutually_exclusive_group(required=True)
    which.add_argument("--segment", metavar="ID", help="one segment id")
    which.add_argument("--all", action="store_true", help="every segment with mode 'visual'")
    b.add_argument("--drive", metavar="NAME", required=True, help="the project drive to build from")
    _common(b)
    b.add_argument("--spacing-m", type=argtypes.float_range(0.05, 50), default=0.75, help="keyframe spacing (default 0.75)")
    b.add_argument("--descriptor-dims", type=argtypes.int_range(4, 128), default=32, help="PCA dimensions kept per descriptor (default 32)")
    b.add_argument("--max-points-per-100m", type=argtypes.int_range(100, 10_000_000), default=9000, help="point budget (default 9000)")
    b.add_argument("--antenna-above-camera-m", type=argtypes.float_range(-5, 5), default=None, metavar="M",
                   help="GNSS antenna height above the camera centre (lever arm; default: the project's "
                        "mapping.antenna_above_camera_m)")
    b.add_argument("--no-walls", action="store_true",
                   help="do not register facade points to the DSM's walls (e.g. when the DSM predates the drive)")
    b.add_argument("--no-route-prior", action="store_true",
                   help="georeference with the similarity alone (no lane-keeping, ground or wall priors)")
    b.add_argument("--quiet", action="store_true", help="no progress lines")
    b.set_defaults(func=run_build)

    r = subparsers.add_parser("relocalise", help="relocalise a drive's frames against a segment's map pack",
                              description="SIFT -> matches with the map pack tiles near the prior -> PnP RANSAC "
                                          "(pycolmap); errors against the drive's reference (<drive>.gt.csv) "
                                          "when there is one.")
    r.add_argument("project", metavar="PROJECT")
    r.add_argument("--segment", metavar="ID", required=True)
    r.add_argument("--drive", metavar="NAME", required=True)
    _common(r)
    r.add_argument("--reference", metavar="CSV", help="reference poses (t_s,x_m,y_m,z_m,...)")
    r.add_argument("--every", type=argtypes.positive_int, default=1, metavar="N", help="use every N-th frame (default 1)")
    r.add_argument("--json", action="store_true", help="print the per-frame results and summary as JSON")
    r.set_defaults(func=run_relocalise)


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--geoid-height-m", type=argtypes.float_range(-110, 90), default=None, metavar="M",
                   help="geoid height above the WGS84 ellipsoid, subtracted from GNSS altitudes "
                        "(default: the project's mapping.geoid_height_m; London ~45.9)")


def _progress_printer(quiet: bool):
    state = {"last": -1}

    def show(frac: float, msg: str) -> None:
        pct = int(frac * 100)
        if not quiet and pct != state["last"]:
            state["last"] = pct
            print(f"[{pct:3d}%] {msg}", file=sys.stderr, flush=True)
    return show


def run_build(args) -> int:
    from geoloc_studio.cli.main import UsageError
    from geoloc_studio.mapping.build import BuildConfig
    from geoloc_studio.mapping.cleanup import CleanupConfig
    from geoloc_studio.mapping.georef import GeorefConfig
    from geoloc_studio.mapping.jobs import JobQueue, MapJob
    from geoloc_studio.mapping.keyframes import KeyframeConfig
    from geoloc_studio.mapping.mappack import PackConfig
    from geoloc_studio.project import Project

    project = Project.load(args.project)
    if args.all:
        segments = [s.id for s in project.model.segments if s.mode == "visual"]
        if not segments:
            raise UsageError(f"{project.file}: no segments with mode 'visual' (run `geoloc-studio forecast` first)")
    else:
        segments = [args.segment]
    off = {}
    if args.no_walls or args.no_route_prior:
        off["wall_shift_sigma_m"] = 0.0
    if args.no_route_prior:
        off.update(route_lateral_sigma_m=0.0, ground_sigma_m=0.0)
    georef = GeorefConfig(**off)
    config = BuildConfig(keyframes=KeyframeConfig(spacing_m=args.spacing_m), georef=georef,
                         cleanup=CleanupConfig(max_points_per_100m=args.max_points_per_100m),
                         pack=PackConfig(descriptor_dims=args.descriptor_dims))
    show = _progress_printer(args.quiet)
    jobs_q = JobQueue(on_update=lambda j: show(j.fraction, f"{j.segment_id}: {j.message}"))
    jobs = [jobs_q.submit(MapJob(project.root, s, args.drive, config, args.geoid_height_m,
                                        args.antenna_above_camera_m)) for s in segments]
    try:
        while not jobs_q.wait(0.5):
            pass
    except KeyboardInterrupt:
        for j in jobs:
            j.cancel()
        jobs_q.wait()
        raise
    finally:
        jobs_q.close()
    failed = 0
    for j in jobs:
        if j.status == "done":
            m = j.result.manifest
            t = ", ".join(f"{k} {v:.1f} s" if k not in j.result.skipped else f"{k} {j.result.made_s[k]:.1f} s (earlier run)"
                          for k, v in j.result.stage_s.items())
            skipped = f" (skipped: {', '.join(j.result.skipped)})" if j.result.skipped else ""
            print(f"{j.segment_id}: map pack {project.relative(project.root / 'maps' / j.segment_id)}: "
                  f"{m['counts']['points']} points, {m['counts']['keyframes']} keyframes, {m['counts']['tiles']} tiles, "
                  f"{m['bytes']['total'] / 1e6:.2f} MB ({(m['bytes_per_100m'] or 0) / 1e6:.2f} MB/100 m), "
                  f"residual to GNSS {m['georef']['rmse_m']:.3f} m RMSE over {m['georef']['inliers']} fixes{skipped}")
            print(f"  stages: {t}; log {project.relative(j.log_path)}")
        else:
            failed += 1
            print(f"{j.segment_id}: {j.status}: {j.error}", file=sys.stderr)
            if j.log_path is not None:
                print(f"  log {project.relative(j.log_path)}", file=sys.stderr)
    return 1 if failed else 0


def run_relocalise(args) -> int:
    from geoloc_studio.mapping.relocalise import relocalise_project, run_path
    from geoloc_studio.project import Project

    project = Project.load(args.project)
    show = _progress_printer(args.json)
    out = relocalise_project(project, args.segment, args.drive, args.reference, args.every, args.geoid_height_m,
                             progress=show)
    s = out["summary"]
    if args.json:
        print(json.dumps(out, indent=1, allow_nan=False))
    else:
        print(f"{args.segment} <- drive {args.drive}: {s['succeeded']}/{s['frames']} frames relocalised "
              f"({s['success_rate']:.1%}), {s['mean_ms']:.0f} ms per frame")
        if out["reference"] and s["median_error_m"] is not None:
            print(f"  error vs {out['reference']}: median {s['median_error_m']:.3f} m, 95th percentile "
                  f"{s['p95_error_m']:.3f} m (horizontal median {s['median_error_h_m']:.3f} m)")
        elif out["reference"]:
            print(f"  error vs {out['reference']}: no relocalised frame has a reference pose")
        else:
            print("  no reference trajectory: errors not computed")
        print(f"  saved {project.relative(run_path(project, args.segment, args.drive))}")
    return 0 if s["success_rate"] > 0 else 1
