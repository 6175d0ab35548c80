"""App responsiveness on the urban_canyon sample: launch -> first useful paint and first full
screen, cursor move -> donut.

Each launch is a whole process started as a user starts it (`geoloc-studio open PROJECT`, with
only the terminal made headless), timed to two moments:
- first useful paint: the project's name, inputs and time window are on screen (``app.first_paint``);
- full screen: the project is read and its Overview drawn, the settings as text (``app.screen_drawn``);
- settings editable: their input fields mounted in its place, a frame later (``app.ready``).

Baselines measured in the same run:
- launch: a bare Textual app (one Static) started the same way, i.e. the framework's floor;
- cursor move: a bare Textual app whose key handler updates one Static (the floor of any
  key -> repaint round trip), plus the parts of ours (sky tracks, donut drawing) on their own.

The first (untimed) launch of each checkout fills the bytecode cache and, as a user's first start
does, leaves the project's caches: the forecast's glance and, since session 7, the start screen
that later starts draw as their first frame (``geoloc_studio/screen_glance.py``). The timed launches are
therefore second starts of an unchanged project. ``--first-start`` adds, in the same interleaved
loop, launches with the kept screen removed first (``PROJECT/cache/app_screen_glance.json``), i.e.
a project's first start, or one after its project file or an input changed. ``--after-build``
adds launches each right after a map build recorded itself in ``project.toml`` (``record_build``,
run by the launched checkout's own code, its status flipped so that the file changes each time):
the start after a build or a save, which was a first start again until session 8 kept the screen
at every write of the project file.

Targets (issue 15): first useful paint and full screen <= 2x the bare app (0.5 s and 1.0 s on
the sample), key -> donut <= 50 ms of our own work. Each moment also reports the child's CPU
time (all threads): on a machine shared with other jobs the CPU-time ratio is the steadier.

    .venv/bin/python benchmarks/bench_app.py [--runs 3] [--project PROJECT] [--compare CHECKOUT]
                                             [--no-bytecode-cache] [--first-start] [--after-build]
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

from geoloc_studio.fsutil import atomic_write_bytes
from geoloc_studio.project.project import LOCK_FILE
from geoloc_studio.screen_glance import glance_path

ROOT = Path(__file__).resolve().parent.parent
# The app keeps recent projects in the user's config dir: the benchmark's launches use a scratch one.
BENCH_ENV = {**os.environ, "XDG_CONFIG_HOME": tempfile.mkdtemp(prefix="bench_app_config_")}


def cache_bytecode(env: dict[str, str]) -> None:
    """Launch as an installed app does: with its modules' bytecode cached (pip compiles a wheel's
    modules when it installs them, as it did Textual's). In a shell with PYTHONDONTWRITEBYTECODE
    set, a source checkout recompiled its ~60 modules at every launch (0.1-0.15 s of CPU) while the
    bare app's Textual was compiled: the cache goes to a scratch folder, not the checkout."""
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    env["PYTHONPYCACHEPREFIX"] = tempfile.mkdtemp(prefix="bench_app_pyc_")
SAMPLE = ROOT / "sample_projects" / "urban_canyon"

# The CLI's own path (`geoloc-studio open`), with GeolocApp.run made headless and watched. As the
# console script does, the child imports the CLI and leaves the app's module (and Textual) to
# `run_app`: GeolocApp is patched as its module loads. (Until session 10 the child imported the app
# first, so Textual loaded before anything of the CLI ran: since then `run_app` pauses the
# cycle collector before that import.)
CHILD_STUDIO = r"""
import sys, threading, time
from importlib.machinery import PathFinder
class PatchStudio:
    def find_spec(self, name, path=None, target=None):
        if name != "geoloc_studio.app.studio":
            return None
        sys.meta_path.remove(self)
        spec = PathFinder.find_spec(name, path)
        exec_module = spec.loader.exec_module
        def patched(module):
            exec_module(module)
            patch(module)
        spec.loader.exec_module = patched
        return spec
sys.meta_path.insert(0, PatchStudio())
def patch(studio):
    run = studio.GeolocApp.run
    class Marked(threading.Event):
        # The times are read as the app sets the event, in its own thread: read by the watching thread
        # once it woke, the process's CPU time also counted what the open worker, started right after
        # the first frame, ran in between (0-0.45 s of it in session 8's runs).
        at = None
        def set(self):
            if self.at is None:
                self.at = (time.time(), time.process_time())
            super().set()
    def headless_run(app, *args, **kwargs):
        names = [n for n in ("first_paint", "screen_drawn") if hasattr(app, n)]  # (a build from before them has neither)
        for name in [*names, "ready"]:
            setattr(app, name, Marked())
        def watch():
            for name in names:
                getattr(app, name).wait()
                print(f"{name} {getattr(app, name).at[0]:.6f} {getattr(app, name).at[1]:.6f}", flush=True)
            app.ready.wait()
            print(f"READY {app.ready.at[0]:.6f} {app.ready.at[1]:.6f}", flush=True)
            app.call_from_thread(app.exit)
        threading.Thread(target=watch, daemon=True).start()
        return run(app, headless=True, size=(160, 50))
    studio.GeolocApp.run = headless_run
from geoloc_studio.cli.main import main
sys.exit(main(["open", sys.argv[1]]))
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


# A map build recording itself (as the app's job thread or `geoloc-studio build-map` does).
CHILD_RECORD = r"""
import sys
from pathlib import Path
from geoloc_studio.mapping.jobs import record_build
from geoloc_studio.project import Project
root = Path(sys.argv[1])
segments = Project.load(root).model.segments
record_build(root, segments[0].id if segments else "seg001", "bench-build", sys.argv[2])
"""


def record_build_in(project: Path, status: str, root: Path = ROOT) -> None:
    """``record_build`` of one (segment, drive) row with ``status``, by the checkout at ``root``."""
    subprocess.run([sys.executable, "-c", CHILD_RECORD, str(project), status], capture_output=True, text=True,
                   timeout=300, cwd=root, check=True, env=BENCH_ENV)


def launch_s(code: str, *args: str, root: Path = ROOT) -> dict[str, tuple[float, float]]:
    """{"first_paint"/"screen_drawn"/"READY": (wall seconds, child CPU seconds)} from the start of a
    fresh process to its first useful paint, its full screen and its editable screen (the bare
    app's one frame is all three). ``root``: the checkout whose geoloc_studio the child imports
    (its working folder comes first on the child's path)."""
    t0 = time.time()
    out = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, timeout=300, cwd=root,
                         check=False, env=BENCH_ENV)
    marks = {}
    for line in out.stdout.splitlines():
        if line.startswith(("first_paint", "screen_drawn", "READY")):
            name, wall, cpu = line.split()
            marks[name] = (float(wall) - t0, float(cpu))
    if "READY" not in marks:
        raise RuntimeError(f"child did not report READY:\n{out.stdout}\n{out.stderr}")
    marks.setdefault("screen_drawn", marks["READY"])
    marks.setdefault("first_paint", marks["screen_drawn"])
    return marks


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
    parser.add_argument("--compare", type=Path, metavar="CHECKOUT",
                        help="another checkout (say main's, from `git archive`) launched alternately with this one")
    parser.add_argument("--no-bytecode-cache", action="store_true",
                        help="keep the shell's PYTHONDONTWRITEBYTECODE (our modules compiled at every launch)")
    parser.add_argument("--first-start", action="store_true",
                        help="also time first starts: each launch after removing the kept start screen")
    parser.add_argument("--after-build", action="store_true",
                        help="also time starts right after a map build recorded itself in project.toml")
    args = parser.parse_args()
    # Absolute: each child runs in its own checkout's folder (a relative --project opened the
    # compared checkout's own copy of the project, so its starts were not the ones timed here).
    args.project = args.project.resolve()
    os.environ["XDG_CONFIG_HOME"] = BENCH_ENV["XDG_CONFIG_HOME"]  # the in-process app of the key benchmark too
    # --after-build records builds in the project file: it is put back as it was at the end.
    project_file = args.project / "project.toml"
    saved = project_file.read_bytes()
    lock = args.project / LOCK_FILE
    had_lock = lock.exists()
    try:
        run_benchmarks(args)
    finally:
        if project_file.read_bytes() != saved:
            atomic_write_bytes(project_file, saved)
        if not had_lock:
            lock.unlink(missing_ok=True)


def run_benchmarks(args) -> None:
    print(f"project: {args.project}")
    if not args.no_bytecode_cache:
        cache_bytecode(BENCH_ENV)
        launch_s(CHILD_BARE)  # not timed: fills the bytecode cache
        launch_s(CHILD_STUDIO, str(args.project))
        if args.compare:
            launch_s(CHILD_STUDIO, str(args.project), root=args.compare)
    print(f"bytecode cached: {'PYTHONDONTWRITEBYTECODE' not in BENCH_ENV}   load average {os.getloadavg()[0]:.1f}")
    # Interleaved, so that a change in the machine's load hits both alike.
    bare, studio, other, studio_first, other_first, studio_built, other_built = [], [], [], [], [], [], []
    for run in range(args.runs):
        bare.append(launch_s(CHILD_BARE))
        if args.after_build:  # (each such start keeps the screen again: the second starts stay second starts)
            status = ("queued", "failed")[run % 2]
            record_build_in(args.project, status)
            studio_built.append(launch_s(CHILD_STUDIO, str(args.project)))
            if args.compare:
                record_build_in(args.project, ("failed", "queued")[run % 2], root=args.compare)
                other_built.append(launch_s(CHILD_STUDIO, str(args.project), root=args.compare))
        if args.first_start:  # before the second starts: each first start keeps the screen again
            glance_path(args.project).unlink(missing_ok=True)
            studio_first.append(launch_s(CHILD_STUDIO, str(args.project)))
            if args.compare:
                glance_path(args.project).unlink(missing_ok=True)
                other_first.append(launch_s(CHILD_STUDIO, str(args.project), root=args.compare))
        studio.append(launch_s(CHILD_STUDIO, str(args.project)))
        if args.compare:
            other.append(launch_s(CHILD_STUDIO, str(args.project), root=args.compare))
    bare_wall, bare_cpu = [b["READY"][0] for b in bare], [b["READY"][1] for b in bare]
    print("launch (fresh process, `geoloc-studio open`, headless 160x50)")
    print(f"  {'bare Textual app (baseline)':<35}  wall {ms(bare_wall)}   CPU {ms(bare_cpu)}")
    rows = [(mark, what, (("studio", studio), ("compare", other))) for mark, what in
            (("first_paint", "first useful paint"), ("screen_drawn", "full screen"), ("READY", "settings editable"))]
    if args.first_start:
        rows += [(mark, f"{what}, 1st start", (("studio", studio_first), ("compare", other_first))) for mark, what in
                 (("first_paint", "first paint"), ("screen_drawn", "full screen"))]
    if args.after_build:
        rows += [(mark, f"{what}, after a build", (("studio", studio_built), ("compare", other_built)))
                 for mark, what in (("first_paint", "first paint"), ("screen_drawn", "full screen"))]
    for mark, what, checkouts in rows:
        for name, runs in checkouts:
            if not runs:
                continue
            wall, cpu = [s[mark][0] for s in runs], [s[mark][1] for s in runs]
            print(f"  {name} {what:<{34 - len(name)}}  wall {ms(wall)}   CPU {ms(cpu)}")
            print(f"    ratio to the bare app        wall {statistics.median(wall) / statistics.median(bare_wall):.2f}x   "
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
    print(f"load average at the end {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
