"""Road networks: split into edges, each edge forecast with the route forecast's engine and rules.

Stage shape (files to files): ``forecast_network(NETWORK, DSM..., ELEMENTS..., OUT.gpkg)`` writes
``OUT.gpkg`` (edges with their GNSS/visual split, the visual segments, QGIS styles) and
``OUT.json`` (the same numbers and the network totals).

Edges: an OSM extract (``.osm.pbf`` / ``.osm``, read with pyosmium) gives its ``highway`` ways of
the chosen classes, split at every node another selected way shares (junctions) and where the
extract cut a way; any line file GDAL reads (GeoPackage, Shapefile, GeoJSON) gives its lines,
split at vertices they share. Tasks are the edges whose midpoints fall in one square tile of
``tile_m``; each reads its own DSM window (tile + ``max_distance_m``) on the worker and returns
its edges' finished output rows (segment rule applied), so the client's serial work per edge is
only concatenating and writing them.
"""

from __future__ import annotations

import itertools
import json
import math
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pyproj import CRS, Transformer

from geoloc_studio.errors import InputError
from geoloc_studio.forecast.shared_sky import DIRECTION_CELL_M

#: OSM highway classes a vehicle drives on (the default selection).
DRIVABLE = ("motorway", "trunk", "primary", "secondary", "tertiary", "unclassified", "residential",
            "living_street", "service", "road", "motorway_link", "trunk_link", "primary_link",
            "secondary_link", "tertiary_link")
def parse_highways(text: str) -> tuple[str, ...] | None:
    """OSM classes from ``drivable`` (:data:`DRIVABLE`), ``all`` (None: every class) or a comma list."""
    if text == "all":
        return None
    return DRIVABLE if text == "drivable" else tuple(h.strip() for h in text.split(",") if h.strip())


ALGORITHM_VERSION = "network-4"  # 2: satellite directions shared per 1 km cell; 3: parts hold output rows; 4: antenna on low steps
#: Steps of a task whose CPU seconds the summary adds up (where the time of a forecast goes).
TASK_STAGES = ("dsm_read", "ground", "horizon", "directions", "visibility", "outputs")


@dataclass
class Edge:
    id: str
    source_id: str  # OSM way id or feature index
    name: str
    highway: str
    xy_m: np.ndarray  # (k, 2) in the network CRS

    @property
    def length_m(self) -> float:
        return float(np.hypot(*np.diff(self.xy_m, axis=0).T).sum())


@dataclass
class Network:
    edges: list[Edge]
    crs: CRS
    source: Path
    notes: list[str] = field(default_factory=list)


def _split(refs: list, coords: np.ndarray, shared: set) -> list[tuple[int, int]]:
    """(start, end) vertex index ranges of a polyline cut at its interior vertices in ``shared``."""
    cuts = [0] + [i for i in range(1, len(refs) - 1) if refs[i] in shared] + [len(refs) - 1]
    return [(a, b) for a, b in itertools.pairwise(cuts) if b > a]


def _read_osm(path: Path, highways: tuple[str, ...] | None) -> tuple[list, list, Counter]:
    import osmium

    ways, skipped = [], Counter()
    fp = (osmium.FileProcessor(str(path)).with_locations()
          .with_filter(osmium.filter.EntityFilter(osmium.osm.WAY)).with_filter(osmium.filter.KeyFilter("highway")))
    try:
        for w in fp:
            hw = w.tags.get("highway", "")
            if (highways is not None and hw not in highways) or w.tags.get("area") == "yes":
                skipped[hw] += 1
                continue
            run: list = []
            for nd in w.nodes:  # a way the extract cut has nodes without a location: keep the located runs
                if nd.location.valid():
                    run.append((nd.ref, nd.location.lon, nd.location.lat))
                elif run:
                    ways.append((w.id, w.tags.get("name", ""), hw, run))
                    run = []
            if len(run) >= 2:
                ways.append((w.id, w.tags.get("name", ""), hw, run))
    except RuntimeError as exc:  # libosmium's message says what is wrong with the file
        raise InputError(f"{path}: cannot read the OSM extract ({exc})", path) from None
    ways = [w for w in ways if len(w[3]) >= 2]
    return ways, [w[3] for w in ways], skipped


def read_network(path: str | Path, crs=None, layer: str | None = None,
                 highways: tuple[str, ...] | None = DRIVABLE) -> Network:
    """The edges of a road network file in ``crs`` (default: the file's own if projected, else UTM).

    ``highways`` selects OSM classes (None: every ``highway`` way); it does not apply to other
    formats, whose every line is a road.
    """
    from geoloc_studio.route import utm_crs_for

    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: network file not found", path)
    notes = []
    if path.name.lower().endswith((".osm.pbf", ".osm", ".pbf")):
        ways, _, skipped = _read_osm(path, highways)
        src = CRS.from_epsg(4326)
        lines = [(str(wid), name, hw, [r for r, _, _ in run], np.array([(lon, lat) for _, lon, lat in run]))
                 for wid, name, hw, run in ways]
        if skipped:
            notes.append(f"{sum(skipped.values())} highway ways of other classes left out "
                         f"({', '.join(f'{k} {v}' for k, v in skipped.most_common(6))})")
    else:
        lines, src = _read_lines(path, layer)
    if not lines:
        raise InputError(f"{path}: no road lines" + (f" of the classes {list(highways)}" if highways else ""), path)
    count = Counter(r for line in lines for r in set(line[3]))
    shared = {r for r, k in count.items() if k > 1}
    for line in lines:  # a way that crosses itself or loops back is cut there too
        shared.update(r for r, k in Counter(line[3]).items() if k > 1)
    allxy = np.vstack([line[4] for line in lines])
    target = CRS.from_user_input(crs) if crs is not None else (src if src.is_projected else utm_crs_for(allxy, src))
    if not target.is_projected:
        raise InputError(f"{path}: the working CRS {target.name} is not projected; give a metric --crs", path)
    tr = Transformer.from_crs(src, target, always_xy=True) if src != target else None
    edges = []
    for sid, name, hw, refs, xy in lines:
        if tr is not None:
            xy = np.column_stack(tr.transform(xy[:, 0], xy[:, 1]))
        for k, (a, b) in enumerate(_split(refs, xy, shared)):
            part = xy[a:b + 1]
            keep = np.r_[True, np.hypot(*np.diff(part, axis=0).T) > 1e-3]
            part = part[keep]
            if len(part) >= 2:
                edges.append(Edge(f"{sid}-{k}", sid, name or "", hw, part))
    if not np.isfinite(np.vstack([e.xy_m for e in edges])).all():
        raise InputError(f"{path}: coordinates do not transform to {target.to_string()}", path)
    return Network(edges, target, path, notes)


def _read_lines(path: Path, layer: str | None):
    import pyogrio
    import shapely

    try:
        meta, _, wkb, columns = pyogrio.raw.read(path, layer=layer)
    except Exception as exc:  # noqa: BLE001 - GDAL's message says what is wrong with the file
        raise InputError(f"{path}: cannot read the network ({exc})", path) from None
    if not meta.get("crs"):
        raise InputError(f"{path}: the file has no CRS", path)
    names = [f.lower() for f in meta["fields"]]
    col = {n: columns[i] for i, n in enumerate(names)}
    lines = []
    for i, g in enumerate(shapely.from_wkb(wkb, on_invalid="ignore")):
        if g is None or g.is_empty:
            continue
        parts = list(g.geoms) if hasattr(g, "geoms") else [g]
        for j, part in enumerate(p for p in parts if p.geom_type == "LineString"):
            xy = np.asarray(part.coords)[:, :2]
            if len(xy) < 2:
                continue
            refs = [(round(x, 2), round(y, 2)) for x, y in xy]  # shared vertices are junctions
            name = str(col["name"][i]) if "name" in col and col["name"][i] is not None else ""
            hw = str(col["highway"][i]) if "highway" in col and col["highway"][i] is not None else ""
            lines.append((f"{i}" if len(parts) == 1 else f"{i}.{j}", name, hw, refs, xy))
    return lines, CRS.from_user_input(meta["crs"])


# ----------------------------------------------------------------------------- tasks


def plan_tasks(network: Network, tile_m: float) -> dict[str, list[int]]:
    """Edge indices per tile ``"col_row"`` of the midpoint, tiles in row-major order."""
    tasks: dict[str, list[int]] = {}
    for i, e in enumerate(network.edges):
        mx, my = e.xy_m[len(e.xy_m) // 2] if len(e.xy_m) > 2 else e.xy_m.mean(axis=0)
        key = f"{math.floor(mx / tile_m)}_{math.floor(my / tile_m)}"
        tasks.setdefault(key, []).append(i)
    return dict(sorted(tasks.items(), key=lambda kv: tuple(int(v) for v in kv[0].split("_"))[::-1]))


def edge_samples(xy_m: np.ndarray, spacing_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(chainage, x, y) every ``spacing_m`` along a polyline, its end included."""
    seg = np.hypot(*np.diff(xy_m, axis=0).T)
    vertex_m = np.concatenate([[0.0], np.cumsum(seg)])
    chain = np.arange(0.0, vertex_m[-1], spacing_m)
    if vertex_m[-1] - (chain[-1] if chain.size else -1.0) > 1e-9:
        chain = np.append(chain, vertex_m[-1])
    return chain, np.interp(chain, vertex_m, xy_m[:, 0]), np.interp(chain, vertex_m, xy_m[:, 1])


def edges_task(edges: list[Edge], dsm_paths: list[str], dtm_path: str | None, crs_wkt: str, settings,
               direction_cell_m: float | None, shortcuts: bool, sky) -> dict[str, np.ndarray]:
    """Run on a worker: the point forecast of every sample of a tile's edges, its DSM window read
    here, then the segment rule and the output rows of each edge (:func:`edge_outputs`).

    ``cpu_s`` in the result: the task's CPU seconds per :data:`TASK_STAGES` step.
    """
    import time

    from geoloc_studio.forecast.points import forecast_points
    from geoloc_studio.terrain import open_dsm

    t0 = time.process_time()
    samples = [edge_samples(e.xy_m, settings.sample_spacing_m) for e in edges]
    x = np.concatenate([s[1] for s in samples])
    y = np.concatenate([s[2] for s in samples])
    pad = settings.max_distance_m + 10.0
    bounds = (x.min() - pad, y.min() - pad, x.max() + pad, y.max() + pad)
    with open_dsm(dsm_paths, crs=crs_wkt) as mosaic:
        dsm = mosaic.read(bounds)
    ground = None
    if dtm_path:
        with open_dsm([dtm_path], crs=crs_wkt) as dtm:
            ground = dtm.read((x.min() - 5, y.min() - 5, x.max() + 5, y.max() + 5)).sample(x, y)
    cpu = {"dsm_read": time.process_time() - t0}
    pf = forecast_points(dsm, x, y, settings, sky, ground_m=ground, cpu_s=cpu, direction_cell_m=direction_cell_m,
                         shortcuts=shortcuts)
    t1 = time.process_time()
    offsets = np.cumsum([0] + [s[0].size for s in samples])
    results = [edge_rules(e, {"chainage_m": samples[j][0], "availability": pf.availability[a:b],
                              "min_usable": pf.min_usable[a:b], "unknown": pf.unknown[a:b],
                              "sky_view_factor": pf.sky_view_factor[a:b]}, settings)
               for j, (e, a, b) in enumerate(zip(edges, offsets[:-1], offsets[1:]))]
    out = edge_outputs(results)
    cpu["outputs"] = time.process_time() - t1
    return {**out, "cpu_s": np.array([cpu.get(k, 0.0) for k in TASK_STAGES])}


# ----------------------------------------------------------------------------- the stage


@dataclass
class EdgeForecast:
    edge: Edge
    chainage_m: np.ndarray
    availability: np.ndarray
    min_usable: np.ndarray
    unknown: np.ndarray
    sky_view_factor: np.ndarray
    visual: list[tuple[float, float]]

    @property
    def visual_m(self) -> float:
        return float(sum(e - s for s, e in self.visual))

    @property
    def mode(self) -> str:
        if not self.visual:
            return "gnss"
        return "visual" if self.visual_m >= self.edge.length_m - 0.01 else "mixed"  # intervals are rounded to 1 cm


def edge_rules(edge: Edge, part: dict[str, np.ndarray], settings) -> EdgeForecast:
    """The route's segment rule on one edge; an edge shorter than ``min_segment_length_m`` that is
    denied all along still counts (it is a piece of a longer denied stretch of the network)."""
    from geoloc_studio.forecast.segments import denied_intervals

    denied = (part["availability"] < settings.availability_threshold) | part["unknown"]
    length = edge.length_m
    visual = denied_intervals(part["chainage_m"], denied, length, min(settings.min_segment_length_m, length),
                              settings.merge_gap_m, settings.margin_m)
    return EdgeForecast(edge, part["chainage_m"], part["availability"], part["min_usable"], part["unknown"],
                        part["sky_view_factor"], visual)


@dataclass
class NetworkSummary:
    edges: int
    samples: int
    length_m: float
    visual_m: float
    unknown_samples: int
    storage_paper_bytes: float
    storage_compact_bytes: float
    tasks: int
    tasks_resumed: int
    workers: int
    seconds: float
    worker_cpu_s: float  # CPU time all workers spent on this run
    peak_worker_rss_mb: float
    notes: list[str]
    task_cpu_s: dict[str, float] = field(default_factory=dict)  # CPU seconds of all tasks per TASK_STAGES step
    driver_s: dict[str, float] = field(default_factory=dict)  # wall seconds of the driver's steps

    def as_dict(self) -> dict:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


def forecast_network(network_path, dsm_paths, element_paths, output, settings, *, dtm_path=None, crs=None,
                     layer=None, highways=DRIVABLE, tile_m: float = 500.0, workers: int | None = None,
                     scheduler: str | None = None, progress: Callable | None = None,
                     direction_cell_m: float | None = DIRECTION_CELL_M, max_hours: float | None = None,
                     note: Callable[[str], None] | None = None, shortcuts: bool = True,
                     cancel=None) -> NetworkSummary:
    """Forecast every edge of ``network_path``; write ``output`` (.gpkg) and its ``.json`` beside it.

    ``direction_cell_m``: samples within one such square share satellite directions
    (:mod:`geoloc_studio.forecast.shared_sky`); ``None`` computes them per sample as a route does.
    ``shortcuts``: see :func:`geoloc_studio.forecast.points.forecast_points` (False: the benchmark's reference).
    ``cancel`` (a ``threading.Event``) stops the run between tiles (``CancelledError``); the tiles
    written so far stay for the next run to resume from.
    Work estimated above ``max_hours`` (default :data:`geoloc_studio.budget.DEFAULT_MAX_HOURS`)
    on the cluster's workers is refused before any task starts; an estimate over a minute goes to ``note``.
    """
    import os
    import time

    from geoloc_studio.forecast.points import sky_inputs, task_time_check
    from geoloc_studio.scale.cluster import open_client, run_tasks, worker_usage
    from geoloc_studio.scale.tiles import PartStore, run_key
    from geoloc_studio.terrain import open_dsm

    t0 = time.perf_counter()
    output = Path(output)
    if output.suffix.lower() != ".gpkg":
        raise InputError(f"{output}: the output must be a .gpkg (a .json is written beside it)", output)
    dsm_paths = [str(p) for p in dsm_paths]
    for p in [*dsm_paths, *([dtm_path] if dtm_path else []), *element_paths]:
        if not Path(p).is_file():
            raise InputError(f"{p}: file not found", Path(p))
    marks, driver = [time.perf_counter()], {}

    def lap(step: str) -> None:  # wall seconds of the driver's steps, each from the end of the last
        marks.append(time.perf_counter())
        driver[step] = round(marks[-1] - marks[-2], 3)

    network = read_network(network_path, crs=crs, layer=layer, highways=highways)
    lap("read_network")
    plan = plan_tasks(network, tile_m)
    key = run_key(ALGORITHM_VERSION, settings.model_dump(mode="json"), network.crs.to_string(), tile_m, direction_cell_m,
                  shortcuts, list(highways or []), layer, *[Path(p) for p in [network_path, *dsm_paths, *element_paths]],
                  *([Path(dtm_path)] if dtm_path else []))
    with open_dsm(dsm_paths, crs=network.crs) as mosaic:
        cell_m, dsm_bounds = mosaic.cell_m, mosaic.bounds
    samples = sum(int(e.length_m // settings.sample_spacing_m) + 2 for e in network.edges)

    def time_check(n_workers: int) -> None:
        task_time_check(samples, settings, element_paths, cell_m, dsm_bounds, n_workers, max_hours, note,
                        f"{output}: {samples:,} samples on {len(network.edges):,} edges",
                        "use a larger --spacing-m or --step-s, fewer --highways, or add workers (--workers, "
                        "--scheduler)")

    if not scheduler:  # a LocalCluster has one worker per core: refused before anything is written
        time_check(workers or os.cpu_count() or 1)
    store = PartStore(output, key)
    todo = {k: v for k, v in plan.items() if not store.done(k)}
    crs_wkt = network.crs.to_wkt()
    n_workers = 0
    with open_client(workers, scheduler) as client:
        n_workers = len(client.scheduler_info()["workers"])
        if scheduler:
            time_check(n_workers)
        lap("cluster_start")
        sky = sky_inputs([Path(p) for p in element_paths], settings)  # after the cluster answers
        lap("satellites")
        before = worker_usage(client)
        run_tasks(client, edges_task,
                  {k: ([network.edges[i] for i in idx], dsm_paths, dtm_path, crs_wkt, settings, direction_cell_m, shortcuts)
                   for k, idx in todo.items()},
                  on_result=store.save, skipped=len(plan) - len(todo), progress=progress, shared={"sky": sky},
                  cancel=cancel)
        after = worker_usage(client)
        lap("tasks")
    lap("cluster_stop")
    usage = (sum(after[w][0] - before.get(w, (0.0, 0.0))[0] for w in after), max(v[1] for v in after.values()))
    parts = [store.load(k) for k in plan]
    task_cpu = np.sum([part["cpu_s"] for part in parts], axis=0)
    cols = _concat_parts(parts)
    del parts  # one copy of the packed rows is enough
    # Same order as the per-edge path had: edge ids' numbers compared as numbers.
    order = np.array(sorted(range(len(cols["edge_id"])), key=lambda n: [
        int(v) if v.isdigit() else v for v in str(cols["edge_id"][n]).replace(".", "-").split("-")]), dtype=np.int64)
    lap("assemble")  # the tasks' rows concatenated and ordered
    summary = _summary(cols, order, len(plan), len(plan) - len(todo), n_workers, time.perf_counter() - t0,
                       network.notes, usage)
    summary.task_cpu_s = {k: round(float(v), 3) for k, v in zip(TASK_STAGES, task_cpu)}
    summary.driver_s = driver
    _write_outputs(output, network, cols, order, summary, settings)  # its JSON's seconds end before the writing
    lap("write")
    summary.seconds = round(time.perf_counter() - t0, 2)
    store.remove()
    return summary


def _summary(cols, order, tasks, resumed, workers, seconds, notes, usage) -> NetworkSummary:
    from geoloc_studio.forecast.segments import COMPACT_PACK_BYTES_PER_M, predicted_storage_bytes

    # Python's sum in edge order, as the per-edge path added them, so the rounded totals are the same.
    visual = sum(cols["edge_visual_m"][order].tolist())
    return NetworkSummary(
        edges=len(order), samples=int(cols["sample_count"].sum()),
        length_m=round(sum(cols["edge_length_m"][order].tolist()), 1), visual_m=round(visual, 1),
        unknown_samples=int(cols["unknown_samples"].sum()),
        storage_paper_bytes=predicted_storage_bytes(visual),
        storage_compact_bytes=predicted_storage_bytes(visual, COMPACT_PACK_BYTES_PER_M),
        tasks=tasks, tasks_resumed=resumed, workers=workers, seconds=round(seconds, 2),
        worker_cpu_s=round(usage[0], 2), peak_worker_rss_mb=round(usage[1], 1), notes=notes)


def _edge_record(r: EdgeForecast) -> dict:
    from geoloc_studio.forecast.segments import COMPACT_PACK_BYTES_PER_M, predicted_storage_bytes

    return {"edge_id": r.edge.id, "source_id": r.edge.source_id, "name": r.edge.name, "highway": r.edge.highway,
            "length_m": round(r.edge.length_m, 2), "visual_m": round(r.visual_m, 2),
            "gnss_m": round(r.edge.length_m - r.visual_m, 2), "mode": r.mode,
            "min_availability": round(float(r.availability.min()), 4),
            "mean_availability": round(float(r.availability.mean()), 4),
            "min_usable": int(r.min_usable.min()), "unknown_samples": int(r.unknown.sum()),
            "mean_sky_view_factor": round(float(r.sky_view_factor.mean()), 4),
            "storage_compact_mb": round(predicted_storage_bytes(r.visual_m, COMPACT_PACK_BYTES_PER_M) / 1e6, 4)}


#: Columns of the ``edges`` layer, in order (:func:`_edge_record`'s keys).
EDGE_FIELDS = ("edge_id", "source_id", "name", "highway", "length_m", "visual_m", "gnss_m", "mode", "min_availability",
               "mean_availability", "min_usable", "unknown_samples", "mean_sky_view_factor", "storage_compact_mb")
SEGMENT_FIELDS = ("edge_id", "name", "start_m", "end_m", "length_m", "min_availability")


def _packed(blobs: list[bytes]) -> tuple[np.ndarray, np.ndarray]:
    """Byte strings (WKB, JSON) as one byte array and their sizes: a part is an .npz read without pickle."""
    return np.frombuffer(b"".join(blobs), dtype=np.uint8), np.array([len(b) for b in blobs], dtype=np.int64)


def _unpacked(data: np.ndarray, sizes: np.ndarray, pick: np.ndarray) -> np.ndarray:
    """The byte strings ``pick`` of ``_packed``'s (data, sizes), in that order."""
    ends = np.cumsum(sizes)
    return np.array([data[e - n:e].tobytes() for n, e in zip(sizes[pick].tolist(), ends[pick].tolist())],
                    dtype=object)


#: Edges the client turns into Python objects (WKB, text, JSON) at a time while writing: beyond the
#: tasks' packed rows (~0.8 KB per edge), its memory is one batch's.
WRITE_BATCH = 50_000


def edge_outputs(results: list[EdgeForecast]) -> dict[str, np.ndarray]:
    """The output rows of a task's edges as columns: the edge and visual-segment layers' fields and
    geometries (WKB), each edge's JSON entry, and the unrounded lengths the totals add up.

    Made in the task, so that the client's work per edge is only concatenating and writing them.
    """
    from shapely import LineString, line_interpolate_point, to_wkb
    from shapely.ops import substring

    records = [_edge_record(r) for r in results]
    lines = [LineString(r.edge.xy_m) for r in results]
    seg_rows, seg_geoms = [], []
    for j, (r, line) in enumerate(zip(results, lines)):
        for s, e in r.visual:
            inside = (r.chainage_m >= s) & (r.chainage_m <= e)
            seg_rows.append((j, s, e, round(e - s, 2),
                             round(float(r.availability[inside].min()) if inside.any() else 0.0, 4)))
            seg_geoms.append(substring(line, s, e) if e - s > 1e-6 else line_interpolate_point(line, s))
    # Each entry as json.dumps(doc, indent=1) writes it two levels down (doc -> "edges" -> entry).
    entries = [json.dumps({**rec, "visual": r.visual}, indent=1).replace("\n", "\n  ").encode()
               for rec, r in zip(records, results)]
    out = {f: np.array([rec[f] for rec in records]) for f in EDGE_FIELDS}
    out["edge_wkb"], out["edge_wkb_bytes"] = _packed(to_wkb(lines).tolist())
    out["segment_wkb"], out["segment_wkb_bytes"] = _packed(to_wkb(seg_geoms).tolist() if seg_geoms else [])
    out["json_entry"], out["json_entry_bytes"] = _packed(entries)  # UTF-8: a text array pads every entry to the longest
    seg = np.array(seg_rows, dtype=np.float64).reshape(-1, 5)
    out.update(segment_edge=seg[:, 0].astype(np.int64), segment_start_m=seg[:, 1], segment_end_m=seg[:, 2],
               segment_length_m=seg[:, 3], segment_min_availability=seg[:, 4],
               edge_length_m=np.array([r.edge.length_m for r in results]),
               edge_visual_m=np.array([r.visual_m for r in results]),
               sample_count=np.array([r.chainage_m.size for r in results], dtype=np.int64))
    return out


def _concat_parts(parts: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """The tasks' columns end to end; segments point at their edge's row in the whole."""
    first = np.cumsum([0] + [len(p["edge_id"]) for p in parts])[:-1]
    names = [k for k in parts[0] if k != "cpu_s"] if parts else []
    cols = {k: np.concatenate([p[k] for p in parts]) for k in names if k != "segment_edge"}
    cols["segment_edge"] = np.concatenate([p["segment_edge"] + f for p, f in zip(parts, first)])
    return cols


def _write_outputs(output: Path, network: Network, cols: dict[str, np.ndarray], order: np.ndarray,
                   summary: NetworkSummary, settings, batch: int | None = None) -> None:
    from geoloc_studio.fsutil import atomic_path

    batch = batch or WRITE_BATCH
    from geoloc_studio.scale.gpkg import EDGES_QML, SEGMENTS_QML, GpkgLayer, write_gpkg

    def column(values: np.ndarray) -> np.ndarray:  # text as Python str objects, as pyogrio writes them
        return values.astype(object) if values.dtype.kind == "U" else values

    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    seg_order = np.argsort(rank[cols["segment_edge"]], kind="stable")  # by edge, each edge's in chainage order

    def batches(n: int) -> list[slice]:  # at least one, so that an empty layer is still made
        return [slice(a, a + batch) for a in range(0, max(n, 1), batch)]

    def layers():
        for k, part in enumerate(batches(len(order))):
            idx = order[part]
            yield GpkgLayer("edges", _unpacked(cols["edge_wkb"], cols["edge_wkb_bytes"], idx), [], list(EDGE_FIELDS),
                            "LineString", EDGES_QML if k == 0 else "",
                            columns=[column(cols[f][idx]) for f in EDGE_FIELDS])
        for k, part in enumerate(batches(len(seg_order))):
            idx = seg_order[part]
            seg_edge = cols["segment_edge"][idx]
            seg_cols = [column(cols["edge_id"][seg_edge]), column(cols["name"][seg_edge])] + [
                cols[f"segment_{f}"][idx] for f in ("start_m", "end_m", "length_m", "min_availability")]
            yield GpkgLayer("visual_segments", _unpacked(cols["segment_wkb"], cols["segment_wkb_bytes"], idx), [],
                            list(SEGMENT_FIELDS), "LineString", SEGMENTS_QML if k == 0 else "", columns=seg_cols)

    write_gpkg(output, layers(), network.crs)
    doc = {"network": str(network.source), "crs": network.crs.to_string(), "settings": settings.model_dump(mode="json"),
           "totals": summary.as_dict(), "edges": []}
    text = json.dumps(doc, indent=1)
    with atomic_path(output.with_suffix(".json")) as tmp, open(tmp, "wb") as f:
        if not len(order):
            f.write(text.encode())
        else:  # the tasks' entries spliced in where json.dumps put the empty list: the same bytes
            f.write((text[:-len("[]\n}")] + "[\n  ").encode())
            for k, part in enumerate(batches(len(order))):
                entries = _unpacked(cols["json_entry"], cols["json_entry_bytes"], order[part]).tolist()
                f.write((b",\n  " if k else b"") + b",\n  ".join(entries))
            f.write(b"\n ]\n}")
