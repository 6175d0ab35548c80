"""Map build + relocalisation benchmark.

    /work/venv/bin/python benchmarks/bench_mapping.py [--project sample_projects/urban_canyon --segment ID]
                                                      [--geoid-height-m 45.9] [--every N]

Without ``--project`` it renders the small test street of ``tests/mapping_fixtures.py`` (a
mapping drive and a QA drive in another lane). With ``--project`` it builds in the project's
own workspace and pack (``cache/mapping/SEG--DRIVE``, ``maps/SEG``), so stages that
``geoloc-studio build-map`` already ran are reused and their times are those of that run; the
size/quality variants run in a hard-linked copy of the workspace under ``cache/``. Prints: build frames/s and stage times, keyframe
georeferencing RMSE against ground truth, QA relocalisation (success, median/p95 error, ms per
frame), pack bytes per 100 m, and the size/quality curve over points kept and descriptor bytes,
against the naive pack (every cleaned point, raw 128-byte SIFT).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from geoloc_studio.fsutil import atomic_write_text
from geoloc_studio.mapping.build import BuildConfig, BuildInputs, build_map
from geoloc_studio.mapping.cleanup import CleanupConfig
from geoloc_studio.mapping.georef import GeorefConfig
from geoloc_studio.mapping.keyframes import load_keyframes
from geoloc_studio.mapping.mappack import MapPack, PackConfig
from geoloc_studio.mapping.relocalise import drive_frames_in_window, reference_positions, relocalise_frames
from geoloc_studio.mapping.sfm import SfmConfig
from geoloc_studio.project import Project


def street_setup(tmp: Path):
    from mapping_fixtures import CAMERA, Street, make_drive

    street = Street(length_m=80)
    frames, fixes, truth, route_xy, route_chain = make_drive(street, 0, 62, 0.5, good_until_m=8, good_from_m=44)
    qa_frames, qa_fixes, qa_truth, _, _ = make_drive(street, 1.3, 60, 1.0, lateral_m=-0.6, seed=5)
    inputs = BuildInputs("street", 40.0, 72.0, 10.0, "EPSG:27700", route_xy, route_chain,
                         {"name": "mapping", "path": "(rendered)", "sha256": "0" * 64}, lambda: (frames, fixes, CAMERA))
    n_window = len(drive_frames_in_window(frames, fixes, route_xy, route_chain, inputs.window_m))
    return inputs, truth, qa_frames, qa_fixes, qa_truth, n_window, (tmp / "ws", tmp / "pack", tmp)


def project_setup(args):
    from geoloc_studio.mapping.jobs import build_inputs, pack_path_for, workspace_for
    from geoloc_studio.mapping.source import read_drive, read_reference
    from geoloc_studio.project import Project

    project = Project.load(args.project)
    inputs = build_inputs(project, args.segment, args.drive, args.geoid_height_m)
    qa_geoid = inputs.source_drive["geoid_height_m"]
    frames, fixes, camera = inputs.load_drive()
    inputs.load_drive = lambda: (frames, fixes, camera)
    mpath = project.resolve(project.model.drive(args.drive).path)
    truth = read_reference(mpath.with_suffix(".gt.csv"))
    qpath = project.resolve(project.model.drive(args.qa_drive).path)
    qa_frames, qa_fixes, _ = read_drive(qpath, project.model.crs, None, qa_geoid)
    qa_truth = read_reference(qpath.with_suffix(".gt.csv"))
    qa_frames = drive_frames_in_window(qa_frames, qa_fixes, inputs.route_xy_m, inputs.route_chainage_m, inputs.window_m)
    n_window = len(drive_frames_in_window(frames, fixes, inputs.route_xy_m, inputs.route_chainage_m, inputs.window_m))
    places = (workspace_for(project, args.segment, args.drive), pack_path_for(project, args.segment),
              project.cache_dir / "bench_mapping")
    return inputs, truth, qa_frames[:: args.every], qa_fixes, qa_truth, n_window, places


def similarity_only_centres(ws: Path, config: GeorefConfig) -> tuple[np.ndarray, np.ndarray]:
    """(stamps_s, keyframe centres) of the SfM model mapped by the GNSS similarity alone."""
    from geoloc_studio.mapping.georef import estimate_georef

    sfm = dict(np.load(ws / "sfm" / "export.npz"))
    kf = {k["name"]: k for k in load_keyframes(ws)["keyframes"]}
    names = [str(n) for n in sfm["image_names"]]
    rot_wc = np.transpose(sfm["cam_from_world"][:, :, :3], (0, 2, 1))
    centres = -np.einsum("kij,kj->ki", rot_wc, sfm["cam_from_world"][:, :, 3])
    fx = [kf[n]["fix"] for n in names]
    fixes = np.array([[f["x_m"], f["y_m"], f["z_m"]] if f else [np.nan] * 3 for f in fx])
    status = np.array([f["status"] if f else -1 for f in fx])
    sigma = np.array([f["sigma_h_m"] if f and f["sigma_h_m"] is not None else np.nan for f in fx])
    chain = np.array([kf[n]["chainage_m"] for n in names])
    g = estimate_georef(centres, rot_wc, fixes, status, sigma, chain, config)
    return np.array([kf[n]["stamp_s"] for n in names]), g.sim.apply(centres)


def refined_without_walls_centres(ws: Path, scratch: Path, inputs: BuildInputs,
                                  config: GeorefConfig) -> tuple[np.ndarray, np.ndarray]:
    """(stamps_s, keyframe centres) of the along-route refinement without the DSM's walls (lane
    and ground priors only), georeferenced again in a scratch copy of the workspace."""
    from geoloc_studio.mapping.georef import run_georef

    tmp = scratch / "no_walls"
    shutil.rmtree(tmp, ignore_errors=True)
    (tmp / "sfm").mkdir(parents=True)
    os.link(ws / "sfm" / "export.npz", tmp / "sfm" / "export.npz")
    shutil.copy(ws / "keyframes.json", tmp / "keyframes.json")
    run_georef(tmp, "no-walls", dataclasses.replace(config, wall_shift_sigma_m=0.0), "no walls", inputs.route_xy_m,
               inputs.route_chainage_m, inputs.ground_m)
    m = np.load(tmp / "georef" / "model.npz")
    out = (m["stamps_s"], m["centres_m"])
    shutil.rmtree(tmp, ignore_errors=True)
    return out


def rmse_vs_truth(stamps_s: np.ndarray, centres_m: np.ndarray, truth: np.ndarray) -> float:
    e = np.linalg.norm(centres_m - reference_positions(stamps_s, truth), axis=1)
    return float(np.sqrt(np.nanmean(e ** 2)))


def along_track_error_m(stamps_s: np.ndarray, centres_m: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Signed error along the true direction of travel, in time order."""
    o = np.argsort(stamps_s)
    ref = reference_positions(stamps_s[o], truth)
    u = np.gradient(ref[:, :2], axis=0)
    u /= np.maximum(np.linalg.norm(u, axis=1), 1e-12)[:, None]
    return ((centres_m[o, :2] - ref[:, :2]) * u).sum(1)


def along_track_svg(path: Path, chainage_m: np.ndarray, curves: dict[str, np.ndarray], title: str) -> None:
    """A plain SVG line chart of along-track error against chainage, one line per curve."""
    w, h, left, right, top, bottom = 760, 300, 60, 20, 34, 40
    lo = min(-0.5, float(np.floor(min(np.nanmin(c) for c in curves.values()) * 2) / 2))
    hi = max(0.5, float(np.ceil(max(np.nanmax(c) for c in curves.values()) * 2) / 2))
    step = 0.5 if hi - lo <= 4 else 1.0
    x0, x1 = float(np.nanmin(chainage_m)), float(np.nanmax(chainage_m))

    def px(c, e):
        return left + (c - x0) / (x1 - x0) * (w - left - right), top + (hi - e) / (hi - lo) * (h - top - bottom)
    parts = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" font-family="sans-serif" font-size="12">',
             f'<rect width="{w}" height="{h}" fill="white"/>',
             f'<text x="{left}" y="20" font-size="14">{title}</text>']
    for e in np.arange(np.ceil(lo / step) * step, hi + 1e-9, step):
        _, y = px(x0, e)
        parts.append(f'<line x1="{left}" y1="{y:.1f}" x2="{w - right}" y2="{y:.1f}" stroke="{"#888" if e == 0 else "#ddd"}"/>')
        parts.append(f'<text x="{left - 6}" y="{y + 4:.1f}" text-anchor="end">{e:+.1f}</text>')
    for c in np.arange(np.ceil(x0 / 100) * 100, x1, 100):
        x, _ = px(c, lo)
        parts.append(f'<text x="{x:.1f}" y="{h - bottom + 16}" text-anchor="middle">{c:.0f}</text>')
    parts.append(f'<text x="{(left + w - right) / 2}" y="{h - 6}" text-anchor="middle">chainage (m); '
                 f'along-track error of the keyframes vs ground truth (m)</text>')
    colours = ["#c0392b", "#e67e22", "#2471a3", "#27ae60"]
    for i, (label, e) in enumerate(curves.items()):
        pts = " ".join(f"{px(c, v)[0]:.1f},{px(c, v)[1]:.1f}" for c, v in zip(chainage_m, e) if np.isfinite(v))
        parts.append(f'<polyline fill="none" stroke="{colours[i % 4]}" stroke-width="1.5" points="{pts}"/>')
        parts.append(f'<text x="{w - right - 4}" y="{top + 14 + 14 * i}" text-anchor="end" fill="{colours[i % 4]}">{label}</text>')
    parts.append("</svg>")
    atomic_write_text(path, "\n".join(parts) + "\n")


def _refined(geo: dict) -> str:
    r = geo.get("refined")
    if not r:
        return "not applied"
    return (f"max {r['correction_max_m']:.2f} m, lane offset {r.get('lane_offset_m', float('nan')):.2f} m "
            f"(lateral RMSE {r.get('lateral_rmse_m', float('nan')):.3f} m over {r['route_constrained_keyframes']} keyframes), "
            f"camera height {r.get('camera_height_m', float('nan')):.2f} m above the DTM")


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--project")
    ap.add_argument("--segment")
    ap.add_argument("--drive", default="mapping")
    ap.add_argument("--qa-drive", default="qa")
    ap.add_argument("--geoid-height-m", type=float, default=None, help="default: the project's mapping.geoid_height_m")
    ap.add_argument("--antenna-above-camera-m", type=float, default=None,
                    help="lever arm, as for build-map (default: the project's mapping.antenna_above_camera_m)")
    ap.add_argument("--curve-every", type=int, default=2, help="QA frames used per curve point: every N-th (default 2)")
    ap.add_argument("--every", type=int, default=1)
    ap.add_argument("--keep", help="keep the workspace here")
    ap.add_argument("--no-pose-priors", action="store_true", help="no GNSS position priors in SfM's last bundle adjustment")
    ap.add_argument("--no-curve", action="store_true", help="skip the size/quality curve")
    ap.add_argument("--along-svg", metavar="PATH", help="write the keyframes' along-track error curves (SVG)")
    args = ap.parse_args()
    tmp = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="bench_mapping_"))
    tmp.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    inputs, truth, qa_frames, qa_fixes, qa_truth, n_window, (ws, pack_dir, scratch) = (
        project_setup(args) if args.project else street_setup(tmp))
    print(f"input: segment {inputs.segment_id} {inputs.start_m:.0f}-{inputs.end_m:.0f} m (+-{inputs.margin_m:.0f} m), "
          f"{n_window} mapping frames in the window, {len(qa_frames)} QA frames (setup {time.perf_counter() - t0:.1f} s)")

    lever = args.antenna_above_camera_m
    if lever is None:
        lever = Project.load(args.project).model.mapping.antenna_above_camera_m if args.project else 0.0
    config = BuildConfig(georef=GeorefConfig(antenna_above_camera_m=lever),
                         sfm=SfmConfig(pose_priors=not args.no_pose_priors))
    res = build_map(inputs, ws, pack_dir, config)
    build_s = sum(res.made_s.values())
    print(f"\nbuild: {build_s:.1f} s, {n_window / build_s:.2f} input frames/s, {res.keyframes} keyframes "
          f"({res.keyframes / build_s:.2f} keyframes/s); reused from an earlier run: {res.skipped or 'none'}")
    for k, v in res.made_s.items():
        print(f"  {k:10s} {v:7.2f} s")
    kfw = load_keyframes(ws)["stats"]
    if kfw.get("window_m"):
        print(f"  keyframe window {kfw['window_m'][0]:.1f}-{kfw['window_m'][1]:.1f} m "
              f"(requested {kfw['requested_window_m'][0]:.1f}-{kfw['requested_window_m'][1]:.1f} m)")
    pack = MapPack.open(pack_dir)
    kf = pack.keyframes()
    ref = reference_positions(kf["stamps_s"], truth)
    err = np.linalg.norm(kf["centres_m"] - ref, axis=1)
    ok = np.isfinite(err)
    geo = pack.manifest["georef"]
    print(f"georeferencing: RMSE vs ground truth {np.sqrt(np.mean(err[ok] ** 2)):.3f} m over {ok.sum()} keyframes "
          f"(max {err[ok].max():.3f} m; target <= 0.2 m); GNSS residual RMSE {geo['rmse_m']:.3f} m over "
          f"{geo['inliers']}/{geo['fixes_used']} fixes, roll prior {'on' if geo['roll_prior_applied'] else 'off'} "
          f"({geo['roll_correction_deg']:.2f} deg)")

    rmse = np.sqrt(np.mean(err[ok] ** 2))
    along = along_track_error_m(kf["stamps_s"], kf["centres_m"], truth)
    chain = np.asarray(kf["chainage_m"])[np.argsort(kf["stamps_s"])]
    bins = np.floor(chain / 20.0) * 20.0
    print(f"  along-track RMS {np.sqrt(np.nanmean(along ** 2)):.3f} m; per 20 m: "
          + " ".join(f"{b:.0f}:{np.nanmean(along[bins == b]):+.3f}" for b in np.unique(bins)))
    print(f"  SfM GNSS position priors: {'off' if args.no_pose_priors else res.info.get('sfm', {}).get('pose_priors', 'on')}")
    sim_only = similarity_only_centres(ws, config.georef)
    ref_err = rmse_vs_truth(*sim_only, truth)
    print(f"  baseline, the similarity alone: RMSE vs ground truth {ref_err:.3f} m "
          f"({ref_err / rmse:.1f}x the refined map's); refinement {_refined(geo)}")
    if (geo.get("refined") or {}).get("wall_points"):
        r = geo["refined"]
        no_walls = refined_without_walls_centres(ws, scratch, inputs, config.georef)
        nw_err = rmse_vs_truth(*no_walls, truth)
        print(f"  baseline, refined without the DSM's walls: {nw_err:.3f} m ({nw_err / rmse:.1f}x); walls: "
              f"{r['wall_points']} facade points, {r['wall_windows_along']} windows fixed along the street, "
              f"{r['wall_windows_across']} across")
        if args.along_svg:
            curves = {f"similarity alone ({ref_err:.2f} m RMSE)": along_track_error_m(*sim_only, truth),
                      f"+ lane and ground ({nw_err:.2f} m)": along_track_error_m(*no_walls, truth),
                      f"+ DSM walls ({rmse:.2f} m)": along_track_error_m(kf["stamps_s"], kf["centres_m"], truth)}
            along_track_svg(Path(args.along_svg), np.asarray(kf["chainage_m"])[np.argsort(kf["stamps_s"])], curves,
                            f"{inputs.segment_id}: georeferencing along the street")
            print(f"  along-track error curve: {args.along_svg}")

    def reloc(p: MapPack, frames):
        _, s = relocalise_frames(p, frames, qa_fixes, qa_truth)
        return s

    s = reloc(pack, qa_frames)
    m = pack.manifest
    print(f"relocalisation (QA drive): {s.succeeded}/{s.frames} = {s.success_rate:.1%} (target >= 95 %), median "
          f"{s.median_error_m:.3f} m (target <= 0.15 m), p95 {s.p95_error_m:.3f} m, {s.mean_ms:.0f} ms per frame "
          f"({', '.join(f'{k} {v:.0f}' for k, v in s.ms_by_step.items())}); rejected poses {s.rejected or 'none'}")
    print(f"pack: {m['counts']['points']} points, {m['counts']['tiles']} tiles, {m['bytes']['total'] / 1e6:.3f} MB over "
          f"{m['mapped_length_m']:.0f} m = {m['bytes_per_100m'] / 1e6:.3f} MB/100 m (target <= 0.5)")

    if args.no_curve:
        if not args.keep:
            shutil.rmtree(tmp, ignore_errors=True)
        return 0
    curve_ws = ws
    if args.project:  # keep the project's workspace as build-map left it
        curve_ws = scratch / "ws"
        shutil.rmtree(scratch, ignore_errors=True)
        shutil.copytree(ws, curve_ws, copy_function=os.link)
    print(f"\nsize/quality curve (cleanup + pack rebuilt; SfM reused; every {args.curve_every}th QA frame):")
    print(f"  {'points/100m':>11s} {'dims':>4s} {'points':>7s} {'MB/100m':>8s} {'success':>8s} {'median_m':>9s} "
          f"{'p95_m':>7s} {'ms':>5s}")
    sub = qa_frames[::args.curve_every]
    rows = []
    for budget, dims in [(None, 128), (None, 64), (None, 32), (9000, 32), (4500, 32), (2000, 32), (4500, 16), (1000, 32)]:
        cfg = dataclasses.replace(config, cleanup=CleanupConfig(max_points_per_100m=budget), pack=PackConfig(descriptor_dims=dims))
        dest = scratch / f"pack_{budget}_{dims}"
        build_map(inputs, curve_ws, dest, cfg)
        p = MapPack.open(dest)
        q = reloc(p, sub)
        rows.append((budget, dims, p.manifest, q))
        print(f"  {budget or 'all'!s:>11s} {dims:4d} {p.manifest['counts']['points']:7d} "
              f"{p.manifest['bytes_per_100m'] / 1e6:8.3f} {q.success_rate:8.1%} {q.median_error_m:9.3f} "
              f"{q.p95_error_m:7.3f} {q.mean_ms:5.0f}")
    naive = rows[0][2]["bytes_per_100m"]
    chosen = next(r for r in rows if r[0] == 9000 and r[1] == 32)[2]["bytes_per_100m"]
    print(f"\ndefault pack vs naive (all points, raw 128-byte SIFT): {chosen / 1e6:.3f} vs {naive / 1e6:.3f} MB/100 m "
          f"= {naive / chosen:.1f}x smaller")
    if not args.keep:
        shutil.rmtree(tmp, ignore_errors=True)
        if args.project:
            shutil.rmtree(scratch, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
