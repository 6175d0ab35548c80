"""The 3D viewer at scale: a synthetic 10 M-point set of map packs, drawn in headless Chromium.

Measures, for the viewer's level of detail (a point budget, nearest tiles densest, messages of
at most 500 k points) against a baseline in the same run that sends every point at once:
- time to first drawn frame: from the browser opening the page to the browser answering a
  render request queued behind every scene message (so the points are decoded and drawn);
- the server's peak memory (VmHWM of its process) and its scene-building time;
- the largest websocket message (viser refuses messages over 50 MB).
A third run without any map points (route and keyframes only) gives the page's floor.

The baseline sends each tile whole (a 10 M-point cloud as one message would be 150 MB, three
times over the cap, so "at once" here means every point, at connection, with no budget).
The server runs in a child process; the parent drives Chromium. Run it under nice:

    nice -n 10 .venv/bin/python benchmarks/bench_viewer.py [--points 10000000] [--runs 1]
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))

CHILD = r"""
import json, sys, time
from geoloc_studio.project import Project
from geoloc_studio.viewer.scene import build_scene
from geoloc_studio.viewer.server import Viewer, ViewState
from geoloc_studio.viewer import lod

def hwm_mb():
    for line in open("/proc/self/status"):
        if line.startswith("VmHWM"):
            return int(line.split()[1]) / 1024

project_dir, mode, budget = sys.argv[1], sys.argv[2], int(sys.argv[3])
t0 = time.perf_counter()
scene = build_scene(Project.load(project_dir))
t_scene = time.perf_counter() - t0
mem_scene = hwm_mb()
if mode == "empty":
    budget = 0
if mode == "baseline":
    lod.MAX_POINTS_PER_MESSAGE = 10**12  # one message per tile, whatever its size
    budget = scene.point_count
t0 = time.perf_counter()
viewer = Viewer(scene, host="127.0.0.1", port=0, state=ViewState(point_budget=budget))
t_serve = time.perf_counter() - t0
print("READY " + json.dumps({"url": viewer.url, "points": scene.point_count, "drawn": viewer.drawn_points,
                             "messages": len(viewer._point_handles), "max_message_mb": viewer.max_message_bytes / 1e6,
                             "scene_s": t_scene, "serve_s": t_serve, "scene_hwm_mb": mem_scene}), flush=True)
viewer.wait_drawn(timeout_s=900)
print("DRAWN " + json.dumps({"t": time.time(), "hwm_mb": hwm_mb()}), flush=True)
sys.stdin.readline()
viewer.close()
"""


def make_pack_set(root: Path, points: int, packs: int = 10) -> Path:
    """A project with ``packs`` map packs along a straight 2 km route, ``points`` in all (kept between runs)."""
    import numpy as np

    from viewer_fixtures import write_pack, write_project

    done = root / "READY"
    if done.exists() and json.loads(done.read_text()) == {"points": points, "packs": packs}:
        return root
    write_project(root, with_pack=False)
    text = (root / "project.toml").read_text().split("[[segments]]")[0]
    segs = []
    per = points // packs
    for k in range(packs):
        seg = {"id": f"seg-{k:02d}", "start_m": 10.0 + k * 29.0, "end_m": 10.0 + k * 29.0 + 28.0, "margin_m": 5.0}
        segs.append(f'[[segments]]\nid = "{seg["id"]}"\nstart_m = {seg["start_m"]}\nend_m = {seg["end_m"]}\nmode = "visual"\n')
        write_pack(root / "maps" / seg["id"], "EPSG:27700", seg, per + (points - per * packs if k == 0 else 0), seed=k,
                   tile_size_m=10.0)
        print(f"  pack {k + 1}/{packs}: {per:,} points", file=sys.stderr, flush=True)
    (root / "project.toml").write_text(text + "\n".join(segs))
    done.write_text(json.dumps({"points": points, "packs": packs}))
    del np
    return root


def run_once(project: Path, mode: str, budget: int, size: tuple[int, int]) -> dict:
    from geoloc_studio.viewer.browser import Browser

    child = subprocess.Popen([sys.executable, "-c", CHILD, str(project), mode, str(budget)], stdout=subprocess.PIPE,
                             stdin=subprocess.PIPE, text=True, cwd=ROOT)
    try:
        line = child.stdout.readline()
        if not line.startswith("READY "):
            raise RuntimeError(f"server child failed ({mode}): {line!r}")
        info = json.loads(line[6:])
        with Browser(size) as browser:
            t0 = time.time()
            browser.open(info["url"], timeout_s=900)
            line = child.stdout.readline()
            if not line.startswith("DRAWN "):
                raise RuntimeError(f"server child failed while drawing ({mode}): {line!r}")
            drawn = json.loads(line[6:])
            info["first_frame_s"] = drawn["t"] - t0
            info["hwm_mb"] = drawn["hwm_mb"]
        child.stdin.write("\n")
        child.stdin.flush()
        child.wait(timeout=60)
    finally:
        if child.poll() is None:
            child.kill()
    return info


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=10_000_000)
    ap.add_argument("--budget", type=int, default=2_000_000)
    ap.add_argument("--runs", type=int, default=1)
    ap.add_argument("--workdir", type=Path, default=Path("/tmp/geoloc-bench-viewer"))
    args = ap.parse_args()
    t0 = time.perf_counter()
    project = make_pack_set(args.workdir, args.points)
    print(f"pack set: {args.points:,} points in 10 packs at {project} ({time.perf_counter() - t0:.1f} s to make or reuse)")
    rows = {"empty": [], "lod": [], "baseline": []}
    for _ in range(args.runs):
        for mode in ("empty", "lod", "baseline"):
            rows[mode].append(run_once(project, mode, args.budget, (1280, 800)))
            r = rows[mode][-1]
            print(f"  {mode:8s} drawn {r['drawn']:>11,} of {r['points']:,} points in {r['messages']:>4} messages "
                  f"(largest {r['max_message_mb']:.1f} MB); first frame {r['first_frame_s']:.2f} s; server peak "
                  f"{r['hwm_mb']:.0f} MB (after building the scene: {r['scene_hwm_mb']:.0f} MB; scene {r['scene_s']:.1f} s, "
                  f"serve {r['serve_s']:.1f} s)", flush=True)

    def best(mode, key):
        return min(r[key] for r in rows[mode])

    floor = best("empty", "first_frame_s")
    ff = best("baseline", "first_frame_s") / best("lod", "first_frame_s")
    ff_above = (best("baseline", "first_frame_s") - floor) / max(best("lod", "first_frame_s") - floor, 1e-3)
    mem = best("baseline", "hwm_mb") / best("lod", "hwm_mb")
    print(f"first drawn frame: lod {best('lod', 'first_frame_s'):.2f} s vs every point {best('baseline', 'first_frame_s'):.2f} s "
          f"= {ff:.1f}x faster; above the {floor:.2f} s of the same page without points (route, keyframes): {ff_above:.1f}x")
    print(f"server peak memory: lod {best('lod', 'hwm_mb'):.0f} MB vs every point {best('baseline', 'hwm_mb'):.0f} MB = "
          f"{mem:.1f}x less")
    print(f"largest message: lod {best('lod', 'max_message_mb'):.1f} MB, every point {best('baseline', 'max_message_mb'):.1f} MB "
          f"(viser's cap 50 MB; all {args.points:,} points in one message: {args.points * 15 / 1e6:.0f} MB)")
    return 0 if math.isfinite(ff) else 1


if __name__ == "__main__":
    sys.exit(main())
