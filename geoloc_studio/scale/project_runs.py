"""A project's road network (``[network]``) and region (``[region]``) as cluster runs.

``forecast-network --project P`` without a NETWORK and ``availability-map --project P`` without
``--bbox`` take these sections; the app's Jobs tab runs the same
:func:`~geoloc_studio.forecast.network.forecast_network` and
:func:`~geoloc_studio.forecast.region.availability_map` with them as a :class:`ForecastJob`, whose
progress (tiles done / total, rate, ETA) it shows like a map build's.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from geoloc_studio.errors import InputError
from geoloc_studio.scale.cluster import ClusterJob, run_cluster_job

#: Where the app writes the runs, relative to the project.
NETWORK_OUTPUT = "exports/network.gpkg"
REGION_OUTPUT = "exports/availability.tif"


def _section(project, name: str, example: str):
    value = getattr(project.model, name)
    if value is None:
        raise InputError(f"{project.file}: no [{name}] section; add one, e.g.\n[{name}]\n{example}", project.file)
    return value


def network_arguments(project) -> dict:
    """``forecast_network``'s network arguments from the project's ``[network]``."""
    from geoloc_studio.forecast.network import parse_highways

    net = _section(project, "network", 'path = "roads.osm.pbf"')
    return {"network_path": project.resolve(net.path), "layer": net.layer, "highways": parse_highways(net.highways),
            "tile_m": net.tile_m}


def region_arguments(project) -> dict:
    """``availability_map``'s box arguments from the project's ``[region]`` (the box in the project CRS)."""
    reg = _section(project, "region", "bbox = [531750, 181350, 532100, 181650]\nspacing_m = 10")
    return {"bbox": list(reg.bbox), "spacing_m": reg.spacing_m, "tile_cells": reg.tile_cells,
            "open_ground_m": reg.open_ground_m}


def run_project(project_root, kind: str, *, workers: int | None = None, scheduler: str | None = None,
                progress: Callable | None = None, cancel=None, note: Callable[[str], None] | None = None):
    """Run the project's ``network`` or ``region`` with its inputs and ``[forecast]`` settings into
    :data:`NETWORK_OUTPUT` / :data:`REGION_OUTPUT`; (output path, summary)."""
    from geoloc_studio.project import Project

    project = Project.load(project_root)
    m = project.model
    dsm = [project.resolve(p) for p in m.inputs.dsm]
    dtm = project.resolve(m.inputs.dtm) if m.inputs.dtm else None
    tle = [project.resolve(p) for p in m.inputs.elements]
    common = {"dtm_path": dtm, "crs": m.crs, "workers": workers, "scheduler": scheduler, "progress": progress,
              "cancel": cancel, "note": note}
    if kind == "network":
        from geoloc_studio.forecast.network import forecast_network

        args = network_arguments(project)
        out = project.root / NETWORK_OUTPUT
        out.parent.mkdir(parents=True, exist_ok=True)
        return out, forecast_network(args.pop("network_path"), dsm, tle, out, m.forecast, **args, **common)
    if kind == "region":
        from geoloc_studio.forecast.region import availability_map

        args = region_arguments(project)
        out = project.root / REGION_OUTPUT
        out.parent.mkdir(parents=True, exist_ok=True)
        return out, availability_map(dsm, tle, args.pop("bbox"), args.pop("spacing_m"), out, m.forecast, **args,
                                     **common)
    raise ValueError(f"kind must be 'network' or 'region', not {kind!r}")


def describe(kind: str, summary) -> str:
    """One line of a finished run's numbers."""
    s = summary
    if kind == "network":
        share = 100 * s.visual_m / s.length_m if s.length_m else 0.0
        return (f"{s.edges} edges, {s.length_m / 1000:.2f} km: visual on {s.visual_m / 1000:.2f} km ({share:.1f} %), "
                f"{s.unknown_samples} samples unknown; {s.tasks} tiles on {s.workers} worker(s) in {s.seconds:.0f} s")
    return (f"{s.street_cells} street cells ({s.street_km2:.3f} km2), mean availability {s.mean_availability:.3f}, "
            f"{s.denied_cells} denied, {s.unknown_cells} unknown; {s.tiles} tiles on {s.workers} worker(s) in "
            f"{s.seconds:.0f} s")


@dataclass
class ForecastJob(ClusterJob):
    """A network or region run as one job (message: tiles done / total, rate, ETA; the numbers when done)."""

    project_root: Path
    kind: str  # network / region
    output: Path | None = None
    summary: object = None

    @property
    def segment_id(self) -> str:
        return "road network" if self.kind == "network" else "region map"

    @property
    def drive(self) -> str:
        return self.scheduler or "local cluster"

    @property
    def title(self) -> str:
        output = NETWORK_OUTPUT if self.kind == "network" else REGION_OUTPUT
        return f"the project's [{self.kind}] into {output} on {self.scheduler or 'a local dask cluster'}"


def run_forecast_job(job: ForecastJob, on_update: Callable | None = None) -> ForecastJob:
    """Run ``job`` in this thread, telling ``on_update(job)`` after every tile."""
    update = on_update or (lambda _j: None)

    def note(text: str) -> None:
        job.message = text
        update(job)

    def work(progress) -> None:
        job.output, job.summary = run_project(job.project_root, job.kind, workers=job.workers,
                                              scheduler=job.scheduler, progress=progress, cancel=job.cancel_event,
                                              note=note)

    def finish() -> None:
        job.status = "done"
        job.message = describe(job.kind, job.summary) + f"; wrote {job.output}"

    return run_cluster_job(job, "tiles", work, finish, on_update,
                           cancelled_hint=" (the tiles done so far are kept: run it again to resume)")
