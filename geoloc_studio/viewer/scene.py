"""What the viewer shows, as plain arrays: map-pack tiles, keyframes, QA poses and the route.

Every position is float32 **relative to the scene origin** (whole metres in the project CRS,
near the shown segments): viser's float16 default, or even float32 of national-grid
coordinates, would turn centimetres into metres. Nothing here imports viser, so the scene is
tested without a browser; ``geoloc_studio.viewer.server`` draws it.

Bad input never stops the viewer: a missing or corrupt pack, tile, keyframe file or saved run
is left out with a warning naming the file (``Scene.warnings``), and a project without packs
still shows its route (and the DSM surface and sky rays, see ``surface`` and ``sky``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from geoloc_studio.errors import GeolocError
from geoloc_studio.viewer.lod import lod_order


@dataclass
class TileLayer:
    """One tile of a map pack, its points in LOD order (prefixes are even subsamples)."""

    segment_id: str
    name: str
    index: int  # running tile number in the scene (colour by tile)
    centre_xy_m: np.ndarray  # absolute, project CRS
    points: np.ndarray  # (n, 3) float32, scene-origin relative
    rgb: np.ndarray  # (n, 3) uint8
    observations: np.ndarray  # (n,) uint16: keyframes that saw the point

    def __len__(self) -> int:
        return len(self.points)


@dataclass
class KeyframeLayer:
    """Keyframe camera poses of one pack (OpenCV camera axes: x right, y down, z forward)."""

    segment_id: str
    names: list[str]
    stamps_s: np.ndarray
    chainage_m: np.ndarray
    positions: np.ndarray  # (k, 3) float32, scene-origin relative
    wxyz: np.ndarray  # (k, 4) world_from_cam
    fov_rad: float  # vertical
    aspect: float  # width / height


@dataclass
class PackLayer:
    segment_id: str
    path: Path
    tiles: list[TileLayer]
    keyframes: KeyframeLayer | None
    manifest_points: int
    bytes_total: int

    @property
    def points(self) -> int:
        return sum(len(t) for t in self.tiles)


@dataclass
class QaLayer:
    """The last saved relocalisation of one drive against one pack."""

    segment_id: str
    drive: str
    created_utc: str
    stale: bool  # the pack was rebuilt after this run
    stamps_s: np.ndarray
    success: np.ndarray  # (m,) bool
    positions: np.ndarray  # (m, 3) float32: the relocalised pose, or where a failed frame was expected (NaN: unknown)
    reference: np.ndarray  # (m, 3) float32 reference camera centre, NaN without one
    error_m: np.ndarray  # (m,) NaN without a reference or on failure
    summary: dict


@dataclass
class RouteLayer:
    chainage_m: np.ndarray
    points: np.ndarray  # (n, 3) float32, scene-origin relative, at ground + a little
    mode: np.ndarray  # (n,) int8, forecast.segments MODE_*
    segments: list[dict]  # id, start_m, end_m, mode, label_xyz, centre_xyz (scene relative), direction_xy (unit)


@dataclass
class Scene:
    name: str
    crs: str
    origin_m: np.ndarray  # (3,) float64, project CRS
    route: RouteLayer | None
    packs: list[PackLayer]
    qa: list[QaLayer]
    segment_ids: list[str]  # the segments shown
    focus: dict[str, np.ndarray]  # segment id -> scene-relative centre (fly-to targets)
    warnings: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)  # facts, not problems: "seg-001: no map pack yet"

    @property
    def tiles(self) -> list[TileLayer]:
        return [t for p in self.packs for t in p.tiles]

    @property
    def point_count(self) -> int:
        return sum(p.points for p in self.packs)

    def relative(self, xyz_m: np.ndarray) -> np.ndarray:
        """Absolute project-CRS positions (..., 3) as float32 relative to the origin."""
        return (np.asarray(xyz_m, np.float64) - self.origin_m).astype(np.float32)


ROUTE_LIFT_M = 0.3  # the route line floats this far above the ground so the surface does not hide it


def build_scene(project, segment_ids: list[str] | None = None, forecast=None, warn=None) -> Scene:
    """The scene of ``project`` for ``segment_ids`` (default: every segment).

    ``forecast`` (a ForecastResult, or None) supplies route heights and the unknown-mode
    samples; without it heights come from the DTM or DSM, or stay at the origin's height.
    ``warn(message)`` is called for every warning as it happens (e.g. to print on stderr).
    """
    warnings: list[str] = []

    def say(msg: str) -> None:
        warnings.append(msg)
        if warn is not None:
            warn(msg)

    model = project.model
    known = [s.id for s in model.segments]
    if segment_ids:
        missing = [s for s in segment_ids if s not in known]
        if missing:
            from geoloc_studio.errors import InputError

            raise InputError(f"{project.file}: no segment {', '.join(repr(m) for m in missing)} "
                             f"(segments: {', '.join(known) or 'none'})", project.file)
        shown = list(segment_ids)
    else:
        shown = known
    route = _route_samples(project, say)
    ground = _route_ground_m(project, route, forecast, say) if route is not None else None

    packs_raw, notes = [], []
    for sid in shown:
        opened = _open_pack(project, sid, say)
        if opened is None:
            if not _pack_dir(project, sid).exists():
                notes.append(f"{sid}: no map pack yet (build it with `geoloc-studio build-map --segment {sid}`)")
            continue
        packs_raw.append((sid, opened))

    origin = _choose_origin(model, shown, route, ground, packs_raw)
    scene = Scene(model.name, model.crs, origin, None, [], [], shown, {}, warnings, notes)
    if route is not None:
        scene.route = _route_layer(scene, model, route, ground, forecast)
        for seg in scene.route.segments:
            if seg["id"] in shown:
                scene.focus[seg["id"]] = seg["centre_xyz"]
    index = 0
    for sid, pack in packs_raw:
        layer = _pack_layer(scene, sid, pack, index, say)
        index += len(layer.tiles)
        scene.packs.append(layer)
        if sid not in scene.focus and layer.tiles:
            scene.focus[sid] = np.median(np.concatenate([t.points[:1000] for t in layer.tiles]), axis=0)
    for sid in [p.segment_id for p in scene.packs]:
        scene.qa.extend(_qa_layers(project, scene, sid, say))
    return scene


# ---------------------------------------------------------------- route
def _route_samples(project, say):
    from geoloc_studio.route import load_project_route

    try:
        return load_project_route(project)
    except GeolocError as exc:
        say(f"route not shown: {exc}")
        return None


def _route_ground_m(project, route, forecast, say) -> np.ndarray:
    """Ground height under every route sample: the forecast's, else the DTM's or the DSM's (NaN: none)."""
    if forecast is not None and len(forecast.chainage_m) == len(route) and np.allclose(forecast.chainage_m, route.chainage_m):
        return np.asarray(forecast.ground_m, np.float64)
    inputs = project.model.inputs
    from geoloc_studio.terrain import open_dsm, robust_ground_m

    pad = 10.0
    bounds = (route.x_m.min() - pad, route.y_m.min() - pad, route.x_m.max() + pad, route.y_m.max() + pad)
    try:
        if inputs.dtm:
            with open_dsm([project.resolve(inputs.dtm)], crs=project.model.crs) as m:
                return m.read(bounds).sample(route.x_m, route.y_m)
        if inputs.dsm:
            with open_dsm([project.resolve(p) for p in inputs.dsm], crs=project.model.crs) as m:
                return robust_ground_m(m.read(bounds), route.x_m, route.y_m)
    except GeolocError as exc:
        say(f"route heights unknown (drawn flat): {exc}")
    return np.full(len(route), np.nan)


def _choose_origin(model, shown, route, ground, packs_raw) -> np.ndarray:
    """Whole metres near the shown segments, so float32 keeps sub-millimetre steps around them."""
    xyz = None
    if route is not None and len(route):
        inside = np.zeros(len(route), bool)
        for s in model.segments:
            if s.id in shown:
                inside |= (route.chainage_m >= s.start_m) & (route.chainage_m <= s.end_m)
        if not inside.any():
            inside[:] = True
        z = np.nanmedian(ground[inside]) if np.isfinite(ground[inside]).any() else math.nan
        xyz = np.array([route.x_m[inside].mean(), route.y_m[inside].mean(), z])
    if packs_raw:
        pack_origin = packs_raw[0][1].origin_m
        xyz = pack_origin.copy() if xyz is None else np.where(np.isfinite(xyz), xyz, pack_origin)
    if xyz is None:
        return np.zeros(3)
    return np.floor(np.nan_to_num(xyz, nan=0.0))


def _route_layer(scene: Scene, model, route, ground, forecast) -> RouteLayer:
    from geoloc_studio.forecast.segments import mode_per_sample

    unknown = forecast.unknown if forecast is not None and len(forecast.unknown) == len(route) else None
    mode = mode_per_sample(route.chainage_m, model.segments, unknown)
    z = np.where(np.isfinite(ground), ground, scene.origin_m[2]) + ROUTE_LIFT_M
    pts = scene.relative(np.column_stack([route.x_m, route.y_m, z]))
    segs = []
    for s in model.segments:
        inside = (route.chainage_m >= s.start_m) & (route.chainage_m <= s.end_m)
        if not inside.any():
            inside[np.argmin(np.abs(route.chainage_m - s.start_m))] = True
        idx = np.flatnonzero(inside)
        a, b = pts[max(idx[0] - 1, 0), :2], pts[min(idx[-1] + 1, len(pts) - 1), :2]
        d = (b - a).astype(np.float64)
        direction = d / np.linalg.norm(d) if np.linalg.norm(d) > 0 else np.array([1.0, 0.0])
        segs.append({"id": s.id, "start_m": s.start_m, "end_m": s.end_m, "mode": s.mode,
                     "label_xyz": pts[idx[0]] + np.array([0, 0, 6.0], np.float32),
                     "centre_xyz": pts[idx[len(idx) // 2]], "direction_xy": direction})
    return RouteLayer(route.chainage_m, pts, mode, segs)


# ---------------------------------------------------------------- map packs
def _pack_dir(project, segment_id: str) -> Path:
    for b in reversed(project.model.map_builds):
        if b.segment_id == segment_id and b.status == "done" and b.map_pack:
            return project.resolve(b.map_pack)
    from geoloc_studio.mapping.jobs import pack_path_for

    return pack_path_for(project, segment_id)


def _open_pack(project, segment_id: str, say):
    from geoloc_studio.mapping.mappack import MapPack

    path = _pack_dir(project, segment_id)
    built = any(b.segment_id == segment_id and b.status == "done" for b in project.model.map_builds)
    if not path.exists():
        if built:
            say(f"{segment_id}: map pack {path} is missing (the project records a finished build)")
        return None
    try:
        # Files are checked tile by tile as they load, so one bad tile costs only itself.
        pack = MapPack.open(path, verify=False)
    except GeolocError as exc:
        say(f"{segment_id}: map pack skipped: {exc}")
        return None
    if pack.manifest.get("crs") != project.model.crs:
        say(f"{segment_id}: map pack skipped: {path / 'manifest.json'} is in {pack.manifest.get('crs')}, "
            f"the project in {project.model.crs} (rebuild the pack)")
        return None
    return pack


def _pack_layer(scene: Scene, segment_id: str, pack, first_index: int, say) -> PackLayer:
    from geoloc_studio.mapping.mappack import read_pcd

    tiles: list[TileLayer] = []
    res = pack.tile_size_m
    for entry in pack.tiles:
        try:
            name = str(entry["name"])
            rel = entry["pcd"]
            # MapPack._read checks the file against the manifest's sha256; the descriptors are not needed here.
            xyz, rgb, obs = read_pcd(pack._read(pack.root, pack.manifest, rel), str(pack.root / rel))
            centre = pack.origin_m[:2] + np.array([float(entry["x_min_m"]), float(entry["y_min_m"])]) + res / 2
        except (GeolocError, KeyError, TypeError, ValueError) as exc:
            say(f"{segment_id}: tile skipped: {exc}")
            continue
        order = lod_order(len(xyz), f"{segment_id}/{name}")
        local = (xyz[order].astype(np.float64) + (pack.origin_m - scene.origin_m)).astype(np.float32)
        finite = np.isfinite(local).all(axis=1)
        if not finite.all():
            say(f"{segment_id}: {pack.root / rel}: {int((~finite).sum())} points with non-finite coordinates dropped")
        tiles.append(TileLayer(segment_id, name, first_index + len(tiles), centre, local[finite], rgb[order][finite],
                               np.minimum(obs[order][finite], 65535).astype(np.uint16)))
    keyframes = None
    try:
        kf = pack.keyframes()
        cam = pack.camera
        keyframes = KeyframeLayer(
            segment_id, kf["names"], kf["stamps_s"], kf["chainage_m"], scene.relative(kf["centres_m"]),
            np.column_stack([kf["quat_xyzw"][:, 3], kf["quat_xyzw"][:, :3]]),
            2.0 * math.atan2(cam.height_px / 2.0, cam.fy_px), cam.width_px / cam.height_px)
    except (GeolocError, KeyError, TypeError, ValueError) as exc:
        say(f"{segment_id}: keyframes not shown: {exc}")
    counts = pack.manifest.get("counts", {})
    return PackLayer(segment_id, pack.root, tiles, keyframes, int(counts.get("points", 0)),
                     int(pack.manifest.get("bytes", {}).get("total", 0)))


# ---------------------------------------------------------------- QA runs
def _qa_layers(project, scene: Scene, segment_id: str, say) -> list[QaLayer]:
    from geoloc_studio.mapping.relocalise import RUNS_DIR, load_run

    folder = project.root / RUNS_DIR
    out = []
    for path in sorted(folder.glob(f"{segment_id}--*.json")) if folder.is_dir() else []:
        drive = path.name.removesuffix(".json").split("--", 1)[1]
        try:
            run = load_run(project, segment_id, drive)
            if run is None:
                continue
            out.append(_qa_layer(project, scene, segment_id, drive, run))
        except (GeolocError, KeyError, TypeError, ValueError) as exc:
            say(f"{segment_id}: QA run skipped: {exc if isinstance(exc, GeolocError) else f'{path}: {exc!r}'}")
            continue
        if run.get("stale"):
            say(f"{segment_id}: QA run of drive '{drive}' ({path.name}) predates the current map pack: relocalise again")
    return out


def _qa_layer(project, scene: Scene, segment_id: str, drive: str, run: dict) -> QaLayer:
    from geoloc_studio.mapping.relocalise import reference_positions
    from geoloc_studio.mapping.source import read_reference

    frames = run["frames"]

    def col(key: str) -> np.ndarray:
        return np.array([math.nan if f.get(key) is None else float(f[key]) for f in frames], np.float64)

    stamps = col("stamp_s")
    success = np.array([bool(f.get("success")) for f in frames])
    pose = np.column_stack([col("x_m"), col("y_m"), col("z_m")]).reshape(-1, 3)
    reference = np.full((len(frames), 3), np.nan)
    if run.get("reference"):
        ref_path = project.resolve(run["reference"])
        reference = reference_positions(stamps, read_reference(ref_path))
    expected = reference.copy()
    # Without a reference, a failed frame is expected between the poses found before and after it.
    ok = success & np.isfinite(pose).all(axis=1)
    if ok.sum() >= 2:
        inside = (stamps >= stamps[ok].min()) & (stamps <= stamps[ok].max()) & ~np.isfinite(expected).all(axis=1)
        for c in range(3):
            expected[inside, c] = np.interp(stamps[inside], stamps[ok], pose[ok, c])
    positions = np.where(ok[:, None], pose, expected)
    return QaLayer(segment_id, drive, str(run.get("created_utc", "")), bool(run.get("stale")), stamps, success,
                   scene.relative(positions), scene.relative(reference), np.where(ok, col("error_m"), np.nan),
                   dict(run["summary"]))
