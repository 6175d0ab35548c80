"""`geoloc-studio demo`: the bundled urban_canyon sample project in the app (or its summary as text)."""

from __future__ import annotations

import argparse
from pathlib import Path

DEMO_PROJECT = "urban_canyon"


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("demo", help="open the bundled urban_canyon sample project in the app "
                                           "(runs its forecast if none is cached)")
    p.add_argument("--summary", action="store_true", help="print the sample project's summary instead of opening the app")
    p.set_defaults(func=run)


def demo_project_dir() -> Path:
    """The sample project, looked up beside the package (a source checkout) or the working folder."""
    import geoloc_studio
    from geoloc_studio.errors import InputError

    candidates = [
        Path(geoloc_studio.__file__).resolve().parent.parent / "sample_projects" / DEMO_PROJECT,
        Path.cwd() / "sample_projects" / DEMO_PROJECT,
    ]
    for c in candidates:
        if (c / "project.toml").exists():
            return c
    raise InputError(
        f"sample project not found (looked in {', '.join(str(c) for c in candidates)}); "
        f"generate it with `python -m geoloc_samples.urban_canyon`"
    )


def run(args) -> int:
    path = demo_project_dir()
    if args.summary:
        print_summary(path)
        return 0
    from geoloc_studio.cli.open import run_app

    return run_app(path, run_forecast=True)


def print_summary(path: Path) -> None:
    """What the app's Overview shows, as text."""
    from geoloc_studio.forecast import load_cached
    from geoloc_studio.forecast.summary import predict_storage, visual_length_m
    from geoloc_studio.project import Project
    from geoloc_studio.route import load_project_route

    project = Project.load(path)
    m = project.model
    route = load_project_route(project)
    print(f"project   {m.name}  ({project.root})")
    print(f"crs       {m.crs}")
    print(f"route     {m.inputs.route.path}: {route.length_m:,.0f} m, {len(route)} samples every {m.forecast.sample_spacing_m:g} m")
    print(f"dsm       {', '.join(m.inputs.dsm)}" + (f"   dtm {m.inputs.dtm}" if m.inputs.dtm else ""))
    print(f"elements  {len(m.inputs.elements)} file(s)   window {m.forecast.start_utc:%Y-%m-%d %H:%M} .. "
          f"{m.forecast.end_utc:%Y-%m-%d %H:%M} UTC every {m.forecast.step_s} s")
    result = load_cached(project)
    segments = m.segments
    if result is not None and not segments:
        segments = result.segments
    visual = [s for s in segments if s.mode == "visual"]
    denied = visual_length_m(segments)
    cached = (f"cached: {result.n_samples} samples x {result.n_epochs} epochs" if result is not None
              else f"not run yet (geoloc-studio forecast {path})")
    print(f"forecast  {cached}")
    print(f"segments  {len(segments)} ({len(visual)} visual), visual length {denied:,.0f} m = {denied / route.length_m:.1%} of the route")
    for s in sorted(segments, key=lambda s: s.start_m):
        print(f"  {s.id}  {s.start_m:8.1f} - {s.end_m:8.1f} m  {s.end_m - s.start_m:6.1f} m  {s.mode:<6}  {s.source}")
    print(f"storage   {predict_storage(denied, m.map_builds).text()}")
    print("open it:  geoloc-studio demo")
