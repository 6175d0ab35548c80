"""The Time tab's own work per key, against the Sky tab's donut in the same run.

Per cursor move the Time tab indexes the series computed once per forecast
(``forecast.timeofday.time_of_day``) and draws its two charts; the baseline is what the Sky tab
does for the same move (sky tracks of one sample and the donut drawn). Both include turning the
canvas into terminal lines. Textual's own compositing is not counted (``bench_app.py`` has it).

    .venv/bin/python benchmarks/bench_time_of_day.py [--project PATH] [--moves 40]

The project needs a cached forecast (``geoloc-studio forecast PROJECT``).
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def _ms(fn, n: int) -> list[float]:
    out = []
    for k in range(n):
        t0 = time.perf_counter()
        fn(k)
        out.append((time.perf_counter() - t0) * 1e3)
    return out


def _line(name: str, ms: list[float]) -> str:
    return f"  {name:<44} median {statistics.median(ms):7.2f} ms  (min {min(ms):.2f}, max {max(ms):.2f})"


def main() -> None:
    from geoloc_studio.app.canvas import CellCanvas
    from geoloc_studio.app.drawing import DonutData, draw_donut
    from geoloc_studio.app.time_drawing import SampleChart, SegmentChart, draw_sample_chart, draw_segment_chart
    from geoloc_studio.forecast import load_cached
    from geoloc_studio.forecast.timeofday import time_of_day
    from geoloc_studio.project import Project

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--project", type=Path, default=ROOT / "sample_projects" / "urban_canyon")
    parser.add_argument("--moves", type=int, default=40)
    parser.add_argument("--size", default="176x50", help="terminal size the tab layout is taken from")
    args = parser.parse_args()
    project = Project.load(args.project)
    f = load_cached(project)
    if f is None:
        raise SystemExit(f"{args.project}: no cached forecast; run: geoloc-studio forecast {args.project}")
    s = project.model.forecast
    w, h = (int(v) for v in args.size.split("x"))
    sample_h, segment_h = max((h - 12) * 3 // 5, 4), max((h - 12) * 2 // 5, 4)  # the tab's 3fr / 2fr
    segs = project.model.segments or [type("S", (), {"start_m": 0.0, "end_m": float(f.chainage_m[-1])})()]
    print(f"project {project.model.name}: {f.n_samples} samples x {f.n_epochs} epochs, {len(f.sat_name)} satellites, "
          f"{len(segs)} segment(s); charts {w}x{sample_h} and {w}x{segment_h} cells, donut 110x40")

    once = _ms(lambda _k: time_of_day(f, s.min_satellites, s.max_pdop), 5)
    tod = time_of_day(f, s.min_satellites, s.max_pdop)
    rng = np.random.default_rng(0)
    samples = rng.integers(0, f.n_samples, args.moves)

    def time_tab(k: int) -> None:
        i = int(samples[k])
        seg = segs[k % len(segs)]  # a new segment every move: the worst case (it is cached while unchanged)
        c1, c2 = CellCanvas(w, sample_h), CellCanvas(w, segment_h)
        draw_sample_chart(c1, SampleChart(tod.at_sample(i), k % f.n_epochs))
        draw_segment_chart(c2, SegmentChart(tod.over_segment(seg.start_m, seg.end_m), k % f.n_epochs, "seg"))
        c1.lines()
        c2.lines()

    def sky_tab(k: int) -> None:
        i = int(samples[k])
        az, el, usable = f.sky_tracks(i)
        c = CellCanvas(110, 40)
        draw_donut(c, DonutData(f.azimuths_deg, f.horizon_deg[i], az, el, usable, [str(x) for x in f.sat_name],
                                [str(x) for x in f.sat_constellation], k % f.n_epochs, cutoff_deg=s.elevation_cutoff_deg))
        c.lines()

    time_tab(0)
    sky_tab(0)  # warm both
    t_time = _ms(time_tab, args.moves)
    t_sky = _ms(sky_tab, args.moves)
    print("series of the whole forecast (once per forecast and fix rule)")
    print(_line("forecast.timeofday.time_of_day", once))
    print(f"cursor move -> charts drawn ({args.moves} moves, random samples and segments)")
    print(_line("Sky tab: sky tracks + donut (baseline)", t_sky))
    print(_line("Time tab: series + both charts", t_time))
    print(f"  ratio Time / Sky                             {statistics.median(t_time) / statistics.median(t_sky):.2f}x")


if __name__ == "__main__":
    main()
