"""App responsiveness on the urban_canyon sample: launch -> first full screen, cursor move -> donut.

Baselines measured in the same run:
- launch: a bare Textual app (one Static) started the same way, i.e. the framework's floor;
- cursor move: a bare Textual app whose key handler updates one Static (the floor of any
  key -> repaint round trip), plus the parts of ours (sky tracks, donut drawing) on their own.

Targets (issue 15): first full screen <= 2x the bare app (1.0 s on the sample), key -> donut
<= 50 ms of our own work. Each launch also reports the child's CPU time (all threads) at that
moment: on a machine shared with other jobs the CPU-time ratio is the steadier of the two.

    /work/venv/bin/python benchmarks/bench_app.py [--runs 3]
"""

from __future__ import annotations

import argparse
import asyncio
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
# The app keeps recent projects in the user's config dir: the benchmark's launches use a scratch one.
BENCH_ENV = {**os.environ, "XDG_CONFIG_HOME": tempfile.mkdtemp(prefix="bench_app_config_")}
SAMPLE = ROOT / "sample_projects" / "urban_canyon"

CHILD_STUDIO = r"""
import sys, threading, time
from geoloc_studio.app.studio import GeolocApp
app = GeolocApp(sys.argv[1])
def watch():
    app.ready.wait()
    print(f"READY {time.time():.6f} {time.process_time():.6f}", flush=True)
    app.call_from_thread(app.exit)
threading.Thread(target=watch, daemon=True).start()
app.run(headless=True, size=(160, 50))
"""

CHILD_BARE = r"""
import time
from textual.app import App
from textual.widgets import Static
class Bare(App):
    def compose(self):
        yield Static("hello")
    def on_mount(self):
        self.call_after_refresh(self.done)
    def done(self):
        print(f"READY {time.time():.6f} {time.process_time():.6f}", flush=True)
        self.exit()
Bare().run(headless=True, size=(160, 50))
"""


def launch_s(code: str, *args: str) -> tuple[float, float]:
    """(wall seconds, child CPU seconds) from the start of a fresh process to its READY line."""
    t0 = time.time()
    out = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, timeout=300, cwd=ROOT,
                         check=False, env=BENCH_ENV)
    for line in out.stdout.splitlines():
        if line.startswith("READY"):
            _, wall, cpu = line.split()
            return float(wall) - t0, float(cpu)
    raise RuntimeError(f"child did not report READY:\n{out.stdout}\n{out.stderr}")


async def cursor_moves(n: int, project: Path) -> dict[str, list[float]]:
    from geoloc_studio.app.panes.sky import SkyPane
    from geoloc_studio.app.studio import GeolocApp

    app = GeolocApp(project)
    times: dict[str, list[float]] = {"press->repaint": [], "move+donut draw": [], "move+donut CPU": [],
                                     "sky_tracks": [], "donut draw": []}
    async with app.run_test(size=(160, 50)) as pilot:
        while not app.ready.is_set():
            await pilot.pause(0.05)
        if app.session.forecast is None:
            raise SystemExit(f"no cached forecast in {project}: run `geoloc-studio forecast {project}` first")
        await pilot.press("3")
        await pilot.pause()
        donut = app.main.pane(SkyPane).donut
        start = app.session.cursor
        for _ in range(n):
            t0 = time.perf_counter()
            await pilot.press("right")
            await pilot.pause()
            times["press->repaint"].append(time.perf_counter() - t0)
        pane = app.main.pane(SkyPane)
        for _ in range(n):
            t0, c0 = time.perf_counter(), time.thread_time()
            # Our whole share of a key on the Sky tab: every pane's redraw, the donut and the time bar.
            app.move_cursor(app.session.cursor + 1)
            donut.render_canvas()
            pane.scrubber.render_canvas()
            times["move+donut draw"].append(time.perf_counter() - t0)
            times["move+donut CPU"].append(time.thread_time() - c0)
        f = app.session.forecast
        for k in range(n):
            t0 = time.perf_counter()
            f.sky_tracks(start + k)
            times["sky_tracks"].append(time.perf_counter() - t0)
        for _ in range(n):
            donut.redraw()
            t0 = time.perf_counter()
            donut.render_canvas()
            times["donut draw"].append(time.perf_counter() - t0)
        times["donut size"] = [donut.size.width, donut.size.height]
    return times


async def bare_key_repaint(n: int) -> list[float]:
    from textual.app import App
    from textual.widgets import Static

    class Bare(App):
        BINDINGS = [("right", "bump", "bump")]
        count = 0

        def compose(self):
            yield Static("0", id="s")

        def action_bump(self):
            self.count += 1
            self.query_one("#s", Static).update(str(self.count))

    app = Bare()
    out = []
    async with app.run_test(size=(160, 50)) as pilot:
        for _ in range(n):
            t0 = time.perf_counter()
            await pilot.press("right")
            await pilot.pause()
            out.append(time.perf_counter() - t0)
    return out


def ms(values: list[float]) -> str:
    return f"median {statistics.median(values) * 1e3:7.1f} ms  (min {min(values) * 1e3:.1f}, max {max(values) * 1e3:.1f})"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3, help="launches of each app")
    parser.add_argument("--moves", type=int, default=30, help="cursor moves measured")
    parser.add_argument("--project", type=Path, default=SAMPLE, help="project to open (with a cached forecast)")
    args = parser.parse_args()
    os.environ["XDG_CONFIG_HOME"] = BENCH_ENV["XDG_CONFIG_HOME"]  # the in-process app of the key benchmark too

    print(f"project: {args.project}")
    # Interleaved, so that a change in the machine's load hits both alike.
    bare, studio = [], []
    for _ in range(args.runs):
        bare.append(launch_s(CHILD_BARE))
        studio.append(launch_s(CHILD_STUDIO, str(args.project)))
    bare_wall, bare_cpu = [b[0] for b in bare], [b[1] for b in bare]
    wall, cpu = [s[0] for s in studio], [s[1] for s in studio]
    print("launch -> first full screen (fresh process, headless 160x50)")
    print(f"  bare Textual app (baseline)  wall {ms(bare_wall)}   CPU {ms(bare_cpu)}")
    print(f"  geoloc-studio sample         wall {ms(wall)}   CPU {ms(cpu)}")
    print(f"  ratio studio / bare          wall {statistics.median(wall) / statistics.median(bare_wall):.2f}x   "
          f"CPU {statistics.median(cpu) / statistics.median(bare_cpu):.2f}x   target <= 2x")

    t = asyncio.run(cursor_moves(args.moves, args.project))
    floor = asyncio.run(bare_key_repaint(args.moves))
    w, h = t.pop("donut size")
    print(f"cursor move -> donut redrawn ({args.moves} moves, Sky tab, donut {w}x{h} cells)")
    print(f"  bare Textual key -> repaint (baseline)  {ms(floor)}")
    print(f"  studio key -> repaint (all widgets)     {ms(t['press->repaint'])}   target < 50 ms")
    print(f"  studio cursor move + donut draw         {ms(t['move+donut draw'])}")
    print(f"    the same in CPU time (our own work)   {ms(t['move+donut CPU'])}   target <= 50 ms")
    print(f"    of which sky_tracks (one sample)      {ms(t['sky_tracks'])}")
    print(f"    of which donut canvas draw            {ms(t['donut draw'])}")
    print(f"  ratio studio / bare key->repaint        {statistics.median(t['press->repaint']) / statistics.median(floor):.2f}x")


if __name__ == "__main__":
    main()
