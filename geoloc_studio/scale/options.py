"""Settings of a network or region run: a project's ``[forecast]`` section, then the command's overrides."""

from __future__ import annotations

from datetime import datetime
from pathlib import Path

from geoloc_studio.errors import InputError

#: argparse destinations that override ForecastSettings fields of the same name
OVERRIDES = ("start_utc", "end_utc", "step_s", "clock_model", "sample_spacing_m", "antenna_height_m",
             "max_distance_m", "azimuth_step_deg", "elevation_cutoff_deg")


def _utc(text: str) -> datetime:
    try:
        return datetime.fromisoformat(text.replace("Z", "+00:00"))
    except ValueError:
        raise InputError(f"{text!r} is not an ISO 8601 time such as 2022-02-04T06:00:00Z") from None


def resolve_inputs(args) -> tuple[list[Path], Path | None, list[Path], str | None, object]:
    """(DSM paths, DTM path, element paths, CRS, ForecastSettings) from ``--project`` and the flags.

    Flags win over the project's values; without a project the defaults of
    :class:`geoloc_studio.project.model.ForecastSettings` apply.
    """
    from geoloc_studio.project.model import ForecastSettings
    from geoloc_studio.project.schema import ValidationError

    dsm = [Path(p) for p in (args.dsm or [])]
    dtm = Path(args.dtm) if args.dtm else None
    tle = [Path(p) for p in (args.tle or [])]
    crs = args.crs
    base = ForecastSettings()
    if getattr(args, "project", None):
        from geoloc_studio.project import Project

        project = Project.load(args.project)
        dsm = dsm or [project.resolve(p) for p in project.model.inputs.dsm]
        if dtm is None and project.model.inputs.dtm and not args.dsm:
            dtm = project.resolve(project.model.inputs.dtm)
        tle = tle or [project.resolve(p) for p in project.model.inputs.elements]
        crs = crs or project.model.crs
        base = project.model.forecast
    if not dsm:
        raise InputError("give --dsm DSM... (or --project PROJECT)")
    if not tle:
        raise InputError("give --tle ELEMENTS... (or --project PROJECT)")
    data = base.model_dump()
    for name in OVERRIDES:
        value = getattr(args, name, None)
        if value is not None:
            data[name] = _utc(value) if name.endswith("_utc") else value
    try:
        settings = ForecastSettings.model_validate(data)
    except ValidationError as exc:
        err = exc.errors()[0]
        where = ".".join(str(p) for p in err["loc"]) or "settings"
        raise InputError(f"{where}: {err['msg'].removeprefix('Value error, ')}") from None
    return dsm, dtm, tle, crs, settings


def add_arguments(p, region: bool = False) -> None:
    """The flags shared by ``forecast-network`` and ``availability-map``."""
    p.add_argument("--project", metavar="PROJECT", help="take DSM, DTM, element sets, CRS and [forecast] settings from "
                                                        "this project (flags override)")
    p.add_argument("--dsm", nargs="+", metavar="DSM", help="DSM tiles (GeoTIFF, VRT, COG, /vsicurl/... paths)")
    p.add_argument("--dtm", metavar="DTM", help="bare-ground raster: the antenna stands on it")
    p.add_argument("--tle", nargs="+", metavar="ELEMENTS", help="TLE/3LE/OMM element-set files")
    p.add_argument("--crs", help="working CRS (projected, metres)")
    p.add_argument("--start", dest="start_utc", metavar="UTC", help="time window start, e.g. 2022-02-04T06:00:00Z")
    p.add_argument("--end", dest="end_utc", metavar="UTC", help="time window end")
    p.add_argument("--step-s", type=int, help="seconds between epochs (default 300)")
    p.add_argument("--clock-model", choices=["per_constellation", "single"])
    p.add_argument("--max-distance-m", type=float, help="horizon ray length (default 500)")
    p.add_argument("--azimuth-step-deg", type=float)
    p.add_argument("--elevation-cutoff-deg", type=float)
    p.add_argument("--antenna-height-m", type=float)
    if not region:
        p.add_argument("--spacing-m", dest="sample_spacing_m", type=float, help="metres between samples on an edge")
    group = p.add_mutually_exclusive_group()
    group.add_argument("--workers", type=int, help="LocalCluster of N one-thread workers (default: one per core)")
    group.add_argument("--scheduler", metavar="ADDRESS", help="an existing dask scheduler, e.g. tcp://10.0.0.5:8786")


def progress_printer(unit: str):
    """A progress callback printing ``done/total, rate, ETA`` to stderr (one line per update)."""
    import sys

    tty = sys.stderr.isatty()

    def show(p) -> None:
        end = "\r" if tty and p.done < p.total else "\n"
        print(f"  {p.text(unit)}" + (f" ({p.skipped} from an earlier run)" if p.skipped else ""), end=end,
              file=sys.stderr, flush=True)

    return show
