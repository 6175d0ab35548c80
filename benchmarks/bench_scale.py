"""Numbers to plan by: road-network forecast throughput, where its time goes, and what coarser settings cost.

Two networks of different kinds: the Helsinki sample (OSM, 1112 drivable edges, 32 km, DSM of
mostly 6 m buildings) and a generated grid city of tall blocks (``scale_scenes.grid_city``: 312
edges, 31 km, 12-180 m towers, UTM 18N). All runs use the sample's element sets and its 24 h
window, 4 constellations, 2 deg / 500 m horizons.

1. **Profile and speed-up** (Helsinki, 1 worker): the per-sample engine of the route forecast
   (``direction_cell_m=None``, the baseline) against directions shared per 1 km cell; CPU seconds
   of every task step and wall seconds of every driver step.
2. **Throughput** at 1 and 2 workers: route-km per worker-hour (wall) and per worker CPU-hour,
   scaling ratio, peak RSS per worker.
3. **Accuracy cost** of the shared directions and of coarser sample spacing / epoch steps:
   denied (visual) length and per-edge disagreement (length of the symmetric difference of the
   visual intervals) against the fine settings (5 m, 300 s), on both networks.
4. The UK estimate from these measurements, the client's serial cost per edge measured on ten
   copies of Helsinki's task parts (11,120 edges); ``--client`` runs only that measurement.

``--shortcuts`` runs only the engine's shortcuts against the engine without them
(``shortcuts=False``: every sample traced, negative horizons exactly) in one run, on both
networks at 1 worker: CPU per step, km per worker CPU-hour, visual length and per-edge
disagreement; the visibility loop against its earlier form with a branch (kept here as the
reference); and the UK estimate from the new rates.

    nice -n 15 .venv/bin/python benchmarks/bench_scale.py [--quick | --client | --shortcuts]
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from numba import njit

ROOT = Path(__file__).resolve().parents[1]
SAMPLE = ROOT / "sample_projects" / "helsinki"
sys.path.insert(0, str(Path(__file__).resolve().parent))

UK_KM, UK_WORKERS = 400_000.0, 32
UK_ROAD_AREA_KM2 = 243_000.0  # land area of the UK: every tile holds a road (an upper bound)
UK_EDGES = 4_000_000  # ~100 m between junctions (OS Open Roads has ~4 million links)


def run(network, dsm, tle, settings, workers, tmp, name, **kw):
    from geoloc_studio.forecast.network import forecast_network

    out = Path(tmp) / f"{name}.gpkg"
    s = forecast_network(network, dsm, tle, out, settings, workers=workers, **kw)
    edges = {e["edge_id"]: e["visual"] for e in json.loads(out.with_suffix(".json").read_text())["edges"]}
    return s, edges


def disagreement_m(a: dict, b: dict) -> float:
    """Sum over edges of the length where exactly one of the two runs says visual."""
    total = 0.0
    for k in a.keys() | b.keys():
        ia, ib = a.get(k, []), b.get(k, [])
        cuts = sorted({v for s, e in [*ia, *ib] for v in (s, e)})
        for lo, hi in itertools.pairwise(cuts):
            mid = (lo + hi) / 2
            if any(s <= mid <= e for s, e in ia) != any(s <= mid <= e for s, e in ib):
                total += hi - lo
    return total


def client_per_edge_s(network, dsm, tle, settings, tmp, crs) -> tuple[float, object, dict]:
    """Wall seconds per edge the client spends after the tasks (concatenating their rows, the
    order, the totals, the GeoPackage and the JSON), on ten copies of one run's parts: one run of
    1112 edges is too small to tell the per-edge cost from one-off costs."""
    import shutil

    from geoloc_studio.forecast import network as nw

    out, keep = Path(tmp) / "client.gpkg", Path(tmp) / "client-parts"

    def keep_parts(p):  # the run removes its parts once written
        if p.done == p.total:
            shutil.copytree(out.with_name(out.name + ".parts"), keep, dirs_exist_ok=True)

    summary = nw.forecast_network(network, dsm, tle, out, settings, workers=1, crs=crs, progress=keep_parts)
    edges = {e["edge_id"]: e["visual"] for e in json.loads(out.with_suffix(".json").read_text())["edges"]}
    parts = []
    for f in sorted(keep.glob("*.npz")):
        with np.load(f) as z:
            part = {k: z[k] for k in z.files}
        parts += [{**part, "edge_id": np.char.add(f"{c}", part["edge_id"])} for c in range(10)]
    net = nw.read_network(network, crs=crs)

    def client(batch: int = nw.WRITE_BATCH) -> int:
        cols = nw._concat_parts(parts)
        order = np.array(sorted(range(len(cols["edge_id"])), key=lambda n: [
            int(v) if v.isdigit() else v for v in str(cols["edge_id"][n]).replace(".", "-").split("-")]))
        totals = nw._summary(cols, order, len(parts), 0, 1, 0.0, [], (0.0, 0.0))
        nw._write_outputs(Path(tmp) / "client-x10.gpkg", net, cols, order, totals, settings, batch)
        return len(order)

    t0 = time.perf_counter()
    n = client()
    seconds = time.perf_counter() - t0
    import tracemalloc  # a second pass: tracing slows the first one's clock down

    peaks = {}
    for label, batch in (("all edges at once", n), (f"batches of {nw.WRITE_BATCH // 25:,}", nw.WRITE_BATCH // 25)):
        tracemalloc.start()
        client(batch)
        peaks[label] = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
    print(f"client after the tasks, {n} edges: {seconds:.2f} s, {1000 * seconds / n:.3f} ms per edge; the parts "
          f"loaded: {sum(v.nbytes for p in parts for v in p.values()) / n / 1000:.2f} KB per edge; peak Python "
          "memory beyond them, written " + ", ".join(f"{k}: {v / 1e6:.1f} MB ({v / n / 1000:.2f} KB per edge)"
                                                    for k, v in peaks.items()))
    return seconds / n, summary, edges


@njit(cache=False)
def _usable_branchy(horizon_deg, group, offsets, unit, elevation_deg, az_index, az_frac, clock, n_clocks, usable):
    """The visibility loop as it was before the branch went (usable counts and the same sums; the
    DOP from them is unchanged code): the reference of the visibility timing."""
    n, a = horizon_deg.shape
    e = offsets.shape[1] - 1
    for i in range(n):
        g = group[i]
        n_c = np.zeros(n_clocks)
        s_c = np.zeros((n_clocks, 3))
        for t in range(e):
            n_c[:] = 0.0
            s_c[:] = 0.0
            xx = xy = xz = yy = yz = zz = 0.0
            count = 0
            for k in range(offsets[g, t], offsets[g, t + 1]):
                i0 = az_index[k] % a
                h0 = horizon_deg[i, i0]
                h1 = horizon_deg[i, (i0 + 1) % a]
                if elevation_deg[k] > h0 + (h1 - h0) * az_frac[k]:
                    ux, uy, uz = unit[k, 0], unit[k, 1], unit[k, 2]
                    xx += ux * ux
                    xy += ux * uy
                    xz += ux * uz
                    yy += uy * uy
                    yz += uy * uz
                    zz += uz * uz
                    c = clock[k]
                    n_c[c] += 1.0
                    s_c[c, 0] += ux
                    s_c[c, 1] += uy
                    s_c[c, 2] += uz
                    count += 1
            usable[i, t] = count + 0 * (xx + xy + xz + yy + yz + zz + n_c.sum() + s_c.sum())


def visibility_loops(project, settings) -> None:
    """CPU per sample of the visibility loop, branchless (the engine) vs with the branch, on
    Helsinki's samples and their horizons; the usable counts must be equal."""
    from pyproj import Transformer

    from geoloc_studio.forecast import network as nw
    from geoloc_studio.forecast.points import sky_inputs
    from geoloc_studio.forecast.shared_sky import group_points, shared_sky, usable_and_pdop
    from geoloc_studio.forecast.visibility import clock_groups
    from geoloc_studio.terrain import horizon_masks, open_dsm, robust_ground_m

    net = nw.read_network(SAMPLE / "Helsinki.osm.pbf", crs=project.model.crs)
    xy = np.vstack([np.column_stack(nw.edge_samples(e.xy_m, settings.sample_spacing_m)[1:]) for e in net.edges])
    x, y = np.unique(xy, axis=0).T
    pad = settings.max_distance_m + 10
    with open_dsm([project.resolve(p) for p in project.model.inputs.dsm], crs=project.model.crs) as m:
        dsm = m.read((x.min() - pad, y.min() - pad, x.max() + pad, y.max() + pad))
    z = robust_ground_m(dsm, x, y) + settings.antenna_height_m
    h = horizon_masks(dsm, x, y, z, settings.azimuth_step_deg, settings.max_distance_m,
                      needed_above_deg=settings.elevation_cutoff_deg).horizon_deg
    sky = sky_inputs([project.resolve(p) for p in project.model.inputs.elements], settings)
    lon, lat = Transformer.from_crs(dsm.crs, "EPSG:4326", always_xy=True).transform(x, y)
    clock = clock_groups(sky.sat_constellation, settings.clock_model)
    group = group_points(x, y)
    sh = shared_sky(np.asarray(lon), np.asarray(lat), z, group, sky.sat_ecef_m,
                    np.isin(sky.sat_constellation, settings.constellations), clock, settings.azimuth_step_deg,
                    settings.elevation_cutoff_deg)
    hc = np.ascontiguousarray(np.nan_to_num(h, nan=0.0))
    old_usable = np.zeros((x.size, sh.offsets.shape[1] - 1), np.int16)
    args = (group, sh.offsets, sh.unit, sh.elevation_deg, sh.az_index, sh.az_frac, sh.clock, int(clock.max()) + 1)
    _usable_branchy(hc[:2], group[:2], *args[1:], old_usable[:2])  # compiled before the clock starts
    usable_and_pdop(h[:2], group[:2], sh, int(clock.max()) + 1)
    t = time.process_time()
    _usable_branchy(hc, *args, old_usable)
    old_s = time.process_time() - t
    t = time.process_time()
    usable, _ = usable_and_pdop(h, group, sh, int(clock.max()) + 1)
    new_s = time.process_time() - t
    print(f"visibility loop on {x.size} Helsinki samples: with the branch {1000 * old_s / x.size:.3f} ms/sample, "
          f"branchless (with its DOP) {1000 * new_s / x.size:.3f} ms/sample: {old_s / new_s:.1f}x; usable counts "
          f"equal: {np.array_equal(usable, old_usable)}")


def uk_estimate(name, s, read_per_mcell, driver_per_edge, settings, tiles=(500.0, 2000.0, 5000.0)) -> None:
    cpu = s.task_cpu_s
    per_km = (sum(cpu.values()) - cpu["dsm_read"] + (s.worker_cpu_s - sum(cpu.values()))) / (s.length_m / 1000)
    for tile_m in tiles:
        pad = settings.max_distance_m + 10
        area_factor = ((tile_m + 2 * pad) / tile_m) ** 2
        read_h = UK_ROAD_AREA_KM2 * 1e6 * area_factor / 1e6 * read_per_mcell / 3600
        work_h = UK_KM * per_km / 3600
        driver_h = UK_EDGES * driver_per_edge / 3600
        total = (work_h + read_h) / UK_WORKERS + driver_h
        print(f"{name:9s} tile {tile_m:5.0f} m: samples {work_h:6.1f} CPU-h + DSM reads {read_h:6.1f} CPU-h "
              f"over {UK_WORKERS} workers = {(work_h + read_h) / UK_WORKERS:5.2f} h, + driver "
              f"{driver_h:4.2f} h serial = {total:5.2f} h (goal < 1 h)")


def dsm_read_per_mcell_s(gdsm) -> float:
    from geoloc_studio.terrain import open_dsm

    with open_dsm([gdsm]) as m:
        b = m.bounds
        t = time.process_time()
        w = m.read((b[0], b[1], b[0] + 3000, b[1] + 3000))
        read_s = time.process_time() - t
    print(f"DSM window read (deflate GeoTIFF, {w.z_m.shape[0]} x {w.z_m.shape[1]} cells): {read_s:.2f} s CPU, "
          f"{read_s / (w.z_m.size / 1e6) * 1000:.1f} ms per million cells")
    return read_s / (w.z_m.size / 1e6)


def shortcuts(hel, grid, tle, fine, tmp, crs, new_hel) -> dict:
    """The engine against the engine without its shortcuts, in this run, on both networks."""
    out = {}
    for net_name, ((network, dsm), kw) in {"helsinki": (hel, {"crs": crs}), "grid city": (grid, {})}.items():
        old, e_old = run(network, dsm, tle, fine, 1, tmp, "old", shortcuts=False, **kw)
        new, e_new = new_hel if net_name == "helsinki" else run(network, dsm, tle, fine, 1, tmp, "new", **kw)
        out[net_name] = new
        for label, s in (("without shortcuts", old), ("with shortcuts   ", new)):
            print(line(f"{net_name} {label}", s))
            print("  task CPU per sample: " + ", ".join(f"{k} {1000 * v / s.samples:.3f} ms"
                                                        for k, v in s.task_cpu_s.items()))
        print(f"  {net_name}: worker CPU {old.worker_cpu_s:.1f} -> {new.worker_cpu_s:.1f} s "
              f"({old.worker_cpu_s / new.worker_cpu_s:.2f}x), horizon step "
              f"{old.task_cpu_s['horizon'] / new.task_cpu_s['horizon']:.2f}x, visibility step "
              f"{old.task_cpu_s['visibility'] / new.task_cpu_s['visibility']:.2f}x; visual {old.visual_m:.1f} m vs "
              f"{new.visual_m:.1f} m, edges disagree on {disagreement_m(e_old, e_new):.1f} m, every edge's visual "
              f"intervals identical: {e_old == e_new}")
    return out


def line(name, s) -> str:
    km = s.length_m / 1000
    cpu = s.worker_cpu_s
    return (f"{name}: {s.edges} edges, {km:.2f} km, {s.samples} samples, {s.tasks} tasks on {s.workers} worker(s); "
            f"wall {s.seconds:.1f} s, worker CPU {cpu:.1f} s ({1000 * cpu / s.samples:.2f} ms/sample); "
            f"{km / (s.seconds / 3600 * s.workers):.0f} km per worker-hour (wall), {km / (cpu / 3600):.0f} km per "
            f"worker CPU-hour; peak worker RSS {s.peak_worker_rss_mb:.0f} MB; visual {s.visual_m:.1f} m")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="skip the per-sample baseline and the coarse variants")
    ap.add_argument("--client", action="store_true", help="only the client's cost per edge (section 4's driver)")
    ap.add_argument("--shortcuts", action="store_true", help="only the shortcuts against the engine without them, "
                    "and the UK estimate")
    args = ap.parse_args()

    from scale_scenes import grid_city

    from geoloc_studio.project import Project

    project = Project.load(SAMPLE)
    fine = project.model.forecast
    hel = (SAMPLE / "Helsinki.osm.pbf", [project.resolve(p) for p in project.model.inputs.dsm])
    tle = [project.resolve(p) for p in project.model.inputs.elements]
    print(f"load average at start: {' '.join(f'{v:.1f}' for v in os.getloadavg())} on {os.cpu_count()} cores")
    with tempfile.TemporaryDirectory() as tmp:
        driver_per_edge, hel_summary, hel_edges = client_per_edge_s(*hel, tle, fine, tmp, project.model.crs)
        if args.client:
            return
        gdsm, groads = grid_city(Path(tmp) / "grid")
        grid = (groads, [gdsm])
        if args.shortcuts:
            print("\n## shortcuts: the engine against the engine without them (1 worker each)")
            news = shortcuts(hel, grid, tle, fine, tmp, project.model.crs, (hel_summary, hel_edges))
            visibility_loops(project, fine)
            read_per_mcell = dsm_read_per_mcell_s(gdsm)
            print(f"load average now {' '.join(f'{v:.1f}' for v in os.getloadavg())}")
            print("\n## UK estimate (the engine with its shortcuts)")
            for name, s in news.items():
                uk_estimate(name, s, read_per_mcell, driver_per_edge, fine, tiles=(2000.0,))
            return
        nets = {"helsinki": (hel, {"crs": project.model.crs}), "grid city": (grid, {})}

        print("\n## 1. profile (Helsinki, 1 worker)")
        s1, e_fine = run(*hel, tle, fine, 1, tmp, "h1", crs=project.model.crs)
        print(line("shared directions (1 km cells)", s1))
        n = s1.samples
        print("  task CPU per sample: " + ", ".join(f"{k} {1000 * v / n:.3f} ms" for k, v in s1.task_cpu_s.items())
              + f"; outside tasks (dask, imports, JIT cache loads) {1000 * (s1.worker_cpu_s - sum(s1.task_cpu_s.values())) / n:.3f} ms")
        print("  driver wall: " + ", ".join(f"{k} {v:.2f} s" for k, v in s1.driver_s.items()))
        if not args.quick:
            s0, e_exact = run(*hel, tle, fine, 1, tmp, "h0", crs=project.model.crs, direction_cell_m=None)
            print(line("per-sample directions (the route engine, baseline)", s0))
            print("  task CPU per sample: " + ", ".join(f"{k} {1000 * v / n:.3f} ms" for k, v in s0.task_cpu_s.items()))
            print(f"  speed-up of the tasks: {sum(s0.task_cpu_s.values()) / sum(s1.task_cpu_s.values()):.1f}x CPU; "
                  f"visibility step {(s0.task_cpu_s['visibility']) / (s1.task_cpu_s['visibility'] + s1.task_cpu_s['directions']):.0f}x; "
                  f"visual {s0.visual_m:.1f} m vs {s1.visual_m:.1f} m, edges disagree on {disagreement_m(e_exact, e_fine):.1f} m")
        read_per_mcell = dsm_read_per_mcell_s(gdsm)

        print("\n## 2. throughput")
        s2, _ = run(*hel, tle, fine, 2, tmp, "h2", crs=project.model.crs)
        print(line("helsinki 1 worker ", s1))
        print(line("helsinki 2 workers", s2))
        print(f"scaling 1 -> 2 workers: {s1.seconds / s2.seconds:.2f}x wall, worker CPU {s1.worker_cpu_s:.1f} -> "
              f"{s2.worker_cpu_s:.1f} s; load average now {os.getloadavg()[0]:.1f}")
        g1, _ = run(*grid, tle, fine, 1, tmp, "g1")
        print(line("grid city 1 worker", g1))
        gn = g1.samples
        print("  task CPU per sample: " + ", ".join(f"{k} {1000 * v / gn:.3f} ms" for k, v in g1.task_cpu_s.items()))

        print("\n## 3. accuracy cost against 5 m samples, 300 s epochs, per-sample directions")
        variants = {"shared directions": {}, "10 m samples": {"sample_spacing_m": 10.0}, "600 s epochs": {"step_s": 600},
                    "10 m + 600 s": {"sample_spacing_m": 10.0, "step_s": 600},
                    "10 m + 900 s": {"sample_spacing_m": 10.0, "step_s": 900}}
        if args.quick:
            variants = {}
        for net_name, ((network, dsm), kw) in nets.items():
            ref, e_ref = run(network, dsm, tle, fine, 2, tmp, "ref", direction_cell_m=None, **kw)
            print(f"{net_name}: fine {ref.visual_m:.1f} m visual of {ref.length_m / 1000:.2f} km "
                  f"({100 * ref.visual_m / ref.length_m:.1f} %), {ref.worker_cpu_s:.1f} s worker CPU")
            for name, change in variants.items():
                s, e = run(network, dsm, tle, fine.model_copy(update=change), 2, tmp, "v", **kw)
                print(f"  {name:18s}: visual {s.visual_m:8.1f} m ({s.visual_m - ref.visual_m:+7.1f} m, "
                      f"{100 * (s.visual_m - ref.visual_m) / max(ref.visual_m, 1):+.1f} %), edges disagree on "
                      f"{disagreement_m(e, e_ref):6.1f} m; worker CPU {s.worker_cpu_s:.1f} s "
                      f"({ref.worker_cpu_s / s.worker_cpu_s:.1f}x less)")

        print("\n## 4. UK estimate")
        for name, s in (("helsinki", s1), ("grid city", g1)):
            uk_estimate(name, s, read_per_mcell, driver_per_edge, fine)


if __name__ == "__main__":
    main()
