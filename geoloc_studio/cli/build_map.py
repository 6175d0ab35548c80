"""`geoloc-studio build-map PROJECT --segment ID --drive NAME`: the visual map pack of a GNSS-denied segment."""

from __future__ import annotations

import argparse
import sys

from geoloc_studio.cli import argtypes
from geoloc_studio.cli.options import add_geoid_option, add_max_hours_option, note_printer, percent_printer


def register(subparsers: argparse._SubParsersAction) -> None:
    b = subparsers.add_parser("build-map", help="build the visual map pack of a segment from a drive",
                              description="Keyframes -> SfM (pycolmap) -> georeferencing -> cleanup -> map pack "
                                          "in PROJECT/maps/<segment>. Resumes where an earlier run stopped.")
    b.add_argument("project", metavar="PROJECT")
    which = b.add_mutually_exclusive_group(required=True)
    which.add_argument("--segment", metavar="ID", help="one segment id")
    which.add_argument("--all", action="store_true", help="every segment with mode 'visual'")
    b.add_argument("--drive", metavar="NAME", required=True, help="the project drive to build from")
    add_geoid_option(b)
    b.add_argument("--spacing-m", type=argtypes.float_range(0.05, 50), default=1.5, help="keyframe spacing (default 1.5)")
    b.add_argument("--descriptor-dims", type=argtypes.int_range(4, 128), default=32,
                   help="PCA dimensions kept per descriptor (default 32)")
    b.add_argument("--max-points-per-100m", type=argtypes.int_range(100, 10_000_000), default=None,
                   help="point budget per 100 m of route (default 1200: the pack's ~0.1 MB per 100 m)")
    b.add_argument("--antenna-above-camera-m", type=argtypes.float_range(-5, 5), default=None, metavar="M",
                   help="GNSS antenna height above the camera centre (lever arm; default: the project's "
                        "mapping.antenna_above_camera_m)")
    b.add_argument("--no-walls", action="store_true",
                   help="do not register facade points to the DSM's walls (e.g. when the DSM predates the drive)")
    b.add_argument("--no-route-prior", action="store_true",
                   help="georeference with the similarity alone (no lane-keeping, ground or wall priors)")
    b.add_argument("--no-pose-priors", action="store_true",
                   help="no GNSS position priors in SfM's last bundle adjustment (the similarity and the "
                        "refinement along the route alone)")
    b.add_argument("--no-odometry", action="store_true",
                   help="do not use the drive's wheel odometry as the distance between keyframes (default: used "
                        "when the drive has an odometry topic and [mapping] use_odometry is true)")
    b.add_argument("--no-final-ba", action="store_true",
                   help="no last bundle adjustment with the refined keyframes as priors (the points are then "
                        "carried by their nearest keyframe's correction)")
    cluster = b.add_mutually_exclusive_group()
    cluster.add_argument("--workers", type=argtypes.int_range(1, 4096), metavar="N",
                         help="build the segments as tasks on a dask LocalCluster of N one-thread workers")
    cluster.add_argument("--scheduler", metavar="ADDRESS",
                         help="build the segments as tasks on an existing dask cluster (tcp://HOST:PORT; the "
                              "workers must see the project folder)")
    b.add_argument("--quiet", action="store_true", help="no progress lines")
    add_max_hours_option(b)
    b.set_defaults(func=run)


def run(args) -> int:
    from geoloc_studio.budget import map_build_work, require_time
    from geoloc_studio.errors import UsageError
    from geoloc_studio.mapping.build import BuildConfig
    from geoloc_studio.mapping.cleanup import CleanupConfig
    from geoloc_studio.mapping.georef import GeorefConfig
    from geoloc_studio.mapping.jobs import JobQueue, MapJob
    from geoloc_studio.mapping.keyframes import KeyframeConfig
    from geoloc_studio.mapping.mappack import PackConfig
    from geoloc_studio.mapping.sfm import SfmConfig
    from geoloc_studio.project import Project

    project = Project.load(args.project)
    if args.all:
        segments = [s.id for s in project.model.segments if s.mode == "visual"]
        if not segments:
            raise UsageError(f"{project.file}: no segments with mode 'visual' (run `geoloc-studio forecast` first)")
    else:
        segments = [args.segment]
    # Keyframes from the segments' lengths (+ the margin each side) before any frame is read;
    # an unknown id is left to the job, which names it.
    margin_m = project.model.forecast.margin_m
    lengths_m = [s.end_m - s.start_m + 2 * margin_m for s in project.model.segments if s.id in segments]
    keyframes = [length / args.spacing_m for length in lengths_m]
    work = map_build_work(keyframes)
    require_time(work, f"{project.file}: the map build of {', '.join(segments)} ({sum(lengths_m):,.0f} m with margins, "
                 f"about {sum(keyframes):,.0f} keyframes every {args.spacing_m:g} m)",
                 "build a shorter segment (split it in the project file) or use a larger --spacing-m", args.max_hours,
                 project.file, None if args.quiet else note_printer)
    off = {}
    if args.no_walls or args.no_route_prior:
        off["wall_shift_sigma_m"] = 0.0
    if args.no_route_prior:
        off.update(route_lateral_sigma_m=0.0, ground_sigma_m=0.0)
    if args.no_odometry:
        off["use_odometry"] = False
    if args.no_final_ba:
        off["final_bundle_adjustment"] = False
    georef = GeorefConfig(**off)
    config = BuildConfig(keyframes=KeyframeConfig(spacing_m=args.spacing_m), georef=georef,
                         sfm=SfmConfig(pose_priors=not args.no_pose_priors),
                         cleanup=CleanupConfig() if args.max_points_per_100m is None
                         else CleanupConfig(max_points_per_100m=args.max_points_per_100m),
                         pack=PackConfig(descriptor_dims=args.descriptor_dims))
    if args.workers or args.scheduler:
        return _on_cluster(args, project, segments, config)
    show = percent_printer(args.quiet)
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
            pack = j.result.pack
            _print_done(project, j.segment_id, pack.describe(), j.result.skipped, pack.describe_uncertainty(),
                        j.result.describe_stages(), project.relative(j.log_path))
        else:
            failed += 1
            print(f"{j.segment_id}: {j.status}: {j.error}", file=sys.stderr)
            if j.log_path is not None:
                print(f"  log {project.relative(j.log_path)}", file=sys.stderr)
    return 1 if failed else 0


def _print_done(project, segment_id, describe, skipped, uncertainty, stages, log) -> None:
    skipped = f" (skipped: {', '.join(skipped)})" if skipped else ""
    print(f"{segment_id}: map pack {project.relative(project.root / 'maps' / segment_id)}: {describe}{skipped}")
    for line in uncertainty:
        print(f"  {line}")
    print(f"  stages: {stages}; log {log}")


def _on_cluster(args, project, segments, config) -> int:
    from geoloc_studio.scale.builds import build_maps_on_cluster

    where = args.scheduler or f"a LocalCluster of {args.workers} worker(s)"
    print(f"building {len(segments)} segment(s) from drive {args.drive} on {where}", file=sys.stderr)
    show = None if args.quiet else (lambda p: print(f"  {p.text('segments')}", file=sys.stderr, flush=True))
    outcomes = build_maps_on_cluster(project.root, segments, args.drive, config, geoid_height_m=args.geoid_height_m,
                                     antenna_above_camera_m=args.antenna_above_camera_m, workers=args.workers,
                                     scheduler=args.scheduler, progress=show)
    failed = 0
    for o in outcomes:
        if o.status == "done":
            _print_done(project, o.segment_id, o.describe, [], o.uncertainty, o.stages, o.log_path)
        else:
            failed += 1
            print(f"{o.segment_id}: {o.status}: {o.error}", file=sys.stderr)
            if o.log_path is not None:
                print(f"  log {o.log_path}", file=sys.stderr)
    print(f"{len(outcomes) - failed} of {len(outcomes)} segment(s) built", file=sys.stderr)
    return 1 if failed else 0
