"""A small real project for the export tests, in any projected CRS: a DSM with one street canyon,
the shared element sets, a real forecast (so the segments are the forecast's own), a GNSS drive
(real MCAP) whose fixes degrade in the canyon, and a map pack written by the real pack writer
from known facade points (so positions can be checked after export)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
from pyproj import Transformer
from rasterio.transform import from_origin

from geoloc_studio.cli.main import main
from geoloc_studio.mapping.frames import Camera
from geoloc_studio.mapping.mappack import DescriptorCodec, MapContent, write_map_pack
from geoloc_studio.project import Project
from terrain_fixtures import write_tif

SETS = sorted((Path(__file__).resolve().parents[1] / "sample_projects" / "urban_canyon" / "tle").glob("*.txt"))
GROUND_M = 40.0
WALL_M = 70.0
HALF_STREET_M = 6.0

TOML = """schema_version = 1
name = "export-{tag}"
crs = "{crs}"

[inputs]
dsm = ["dsm.tif"]
elements = [{elements}]

[[inputs.drives]]
name = "survey"
path = "drives/survey.mcap"

[inputs.route]
path = "route.geojson"

[forecast]
sample_spacing_m = 5.0
azimuth_step_deg = 4.0
max_distance_m = 120.0
start_utc = 2022-02-04T06:00:00Z
end_utc = 2022-02-04T12:00:00Z
step_s = 900
margin_m = 10.0

[mapping]
geoid_height_m = {geoid}
"""


def route_xy(x0: float, y0: float) -> np.ndarray:
    """East 300 m (the canyon at 120-220 m), then 150 m to the north-east."""
    return np.array([[x0, y0], [x0 + 300.0, y0], [x0 + 300.0 + 106.066, y0 + 106.066]])


def make_project(root: Path, crs: str, x0: float, y0: float, geoid_height_m: float = 47.0, tag: str = "a") -> Project:
    root.mkdir(parents=True, exist_ok=True)
    z = np.full((520, 700), GROUND_M, np.float32)  # 1 m cells from (x0 - 150, y0 + 370)
    row = 370  # the row of y = y0
    z[row - 50: row - int(HALF_STREET_M), 150 + 120: 150 + 220] = WALL_M
    z[row + int(HALF_STREET_M): row + 50, 150 + 120: 150 + 220] = WALL_M
    write_tif(root / "dsm.tif", z, from_origin(x0 - 150, y0 + 370, 1, 1), crs=crs)
    (root / "tle").mkdir(exist_ok=True)
    for s in SETS:
        shutil.copy(s, root / "tle" / s.name)
    route = {"type": "FeatureCollection", "crs": {"type": "name", "properties": {"name": crs}},
             "features": [{"type": "Feature", "properties": {},
                           "geometry": {"type": "LineString", "coordinates": route_xy(x0, y0).tolist()}}]}
    (root / "route.geojson").write_text(json.dumps(route))
    elements = ", ".join(f'"tle/{s.name}"' for s in SETS)
    (root / "project.toml").write_text(TOML.format(tag=tag, crs=crs, elements=elements, geoid=geoid_height_m))
    write_drive(root / "drives" / "survey.mcap", crs, x0, y0, geoid_height_m)
    return Project.load(root)


def write_drive(path: Path, crs: str, x0: float, y0: float, geoid_height_m: float) -> None:
    """GNSS fixes every metre along the first leg: RTK outside the canyon, no fix inside it."""
    from geoloc_studio.drives.write import DriveWriter

    path.parent.mkdir(parents=True, exist_ok=True)
    to_wgs = Transformer.from_crs(crs, "EPSG:4326", always_xy=True)
    with DriveWriter(path) as w:
        for i, s in enumerate(np.arange(0.0, 300.0, 1.0)):
            lon, lat = to_wgs.transform(x0 + s, y0 - 1.5)
            status = 0 if 125 <= s <= 215 else 2
            sigma = 4.0 if status == 0 else 0.02
            w.navsat_fix(int((1000 + i * 0.2) * 1e9), lat, lon, GROUND_M + 1.5 + geoid_height_m, status,
                         [sigma**2, 0, 0, 0, sigma**2, 0, 0, 0, (2 * sigma) ** 2])


def forecast(root: Path) -> Project:
    assert main(["forecast", str(root)]) == 0
    return Project.load(root)


def facade_points(x0: float, y0: float, start_m: float, end_m: float) -> np.ndarray:
    """Points on both canyon walls every 0.5 m along and 1 m up, project CRS."""
    s = np.arange(max(start_m, 120.0), min(end_m, 220.0), 0.5)
    h = np.arange(GROUND_M + 0.5, GROUND_M + 12.0, 1.0)
    ss, hh = np.meshgrid(s, h)
    out = []
    for side in (-1, 1):
        out.append(np.column_stack([x0 + ss.ravel(), np.full(ss.size, y0 + side * HALF_STREET_M), hh.ravel()]))
    return np.concatenate(out)


def write_pack(project: Project, segment_id: str, x0: float, y0: float) -> dict:
    """A map pack for ``segment_id`` written by the real pack writer; returns its manifest."""
    seg = project.model.segment(segment_id)
    pts = facade_points(x0, y0, seg.start_m, seg.end_m)
    rng = np.random.default_rng(0)
    sift = rng.integers(0, 120, size=(len(pts), 128)).astype(np.float32)
    codec = DescriptorCodec.fit(sift, 16)
    kf_s = np.arange(seg.start_m, min(seg.end_m, 300.0), 1.0)
    centres = np.column_stack([x0 + kf_s, np.full(kf_s.size, y0 - 1.5), np.full(kf_s.size, GROUND_M + 1.6)])
    content = MapContent(
        segment={"id": seg.id, "start_m": seg.start_m, "end_m": seg.end_m, "margin_m": 10.0}, crs=project.model.crs,
        points_m=pts, colors=rng.integers(0, 255, size=(len(pts), 3)).astype(np.uint8),
        observations=np.full(len(pts), 4), descriptors=codec.encode(sift), codec=codec,
        keyframe_names=[f"kf{i:04d}.jpg" for i in range(len(kf_s))], keyframe_stamps_s=1000 + kf_s / 5,
        keyframe_chainage_m=kf_s, keyframe_centres_m=centres,
        keyframe_quat_xyzw=np.tile([0.0, 0.0, 0.0, 1.0], (len(kf_s), 1)),
        camera=Camera(480, 360, 400.0, 400.0, 240.0, 180.0),
        source_drive={"name": "survey", "path": "drives/survey.mcap", "sha256": "0" * 64})
    return write_map_pack(content, project.root / "maps" / segment_id)


def write_qa_report(project: Project, verdicts: dict[str, str], checked_pack_utc: str | None = None) -> Path:
    """PROJECT/qa/report.json in the QA report's contract ({"verdict", "segments": [{id, verdict, reasons,
    map_pack: {created_utc of the pack it checked}}]}); by default it checked the pack now on disk."""
    path = project.root / "qa" / "report.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    segs = []
    for k, v in verdicts.items():
        manifest = project.root / "maps" / k / "manifest.json"
        created = checked_pack_utc or (json.loads(manifest.read_text())["created_utc"] if manifest.exists() else None)
        segs.append({"id": k, "verdict": v, "reasons": [] if v == "ready" else ["coverage 80 % < 95 %"],
                     "map_pack": {"present": created is not None, "created_utc": created}})
    overall = "ready" if all(v == "ready" for v in verdicts.values()) else "needs work"
    path.write_text(json.dumps({"verdict": overall, "segments": segs}))
    return path
