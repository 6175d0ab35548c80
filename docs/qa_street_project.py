"""Make the second project of docs/qa.md, one that is not a bundled sample: the test street of
``tests/mapping_fixtures.py`` (ray-cast with open3d) stretched to 110 m and moved to Berlin
(ETRS89 / UTM 33N), with a DSM ray-cast from the same scene, the bundled element sets, and a
mapping and a QA drive (ROS 2 MCAP) at real times on 2022-02-04.

    .venv/bin/python docs/qa_street_project.py /tmp/qa_street

Then: ``geoloc-studio forecast``, ``build-map``, ``relocalise``, ``qa`` on it (see docs/qa.md).
"""

from __future__ import annotations

import shutil
import sys
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))

from geoloc_samples.street_project import write_street_drive, write_street_project  # noqa: E402
from mapping_fixtures import CAMERA, ORIGIN_M, Street, make_drive  # noqa: E402

CRS = "EPSG:25833"
ORIGIN = np.array([391000.0, 5819000.0, ORIGIN_M[2]])  # Berlin-Mitte; heights as in the fixture
LENGTH_M = 110.0
SEGMENT = (55.0, 115.0)  # chainage = local x + 30


def dsm_from_scene(street: Street, x0: float, x1: float, y0: float, y1: float, cell_m: float = 1.0) -> np.ndarray:
    """Surface heights (rows north to south) by casting rays straight down onto the scene."""
    import open3d as o3d

    xs = np.arange(x0, x1, cell_m) + cell_m / 2
    ys = np.arange(y1, y0, -cell_m) - cell_m / 2
    gx, gy = np.meshgrid(xs, ys)
    rays = np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, 200.0), np.zeros(gx.size), np.zeros(gx.size),
                            -np.ones(gx.size)]).astype(np.float32)
    t = street.scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy()
    z = np.where(np.isfinite(t), 200.0 - t, 0.0)
    return np.maximum(z, 0.0).reshape(gx.shape)


def write_drive(path: Path, frames, fixes, truth, t0: datetime) -> None:
    """The drive at ``t0`` (make_drive stamps start at 1000 s) in Berlin, with its ground truth."""
    write_street_drive(path, frames, fixes, CAMERA, CRS, shift_s=t0.timestamp() - 1000.0,
                       move_xy_m=ORIGIN[:2] - ORIGIN_M[:2], truth=truth)


def main(dest: str) -> None:
    from rasterio.transform import from_origin

    from terrain_fixtures import write_tif

    root = Path(dest)
    (root / "drives").mkdir(parents=True, exist_ok=True)
    street = Street(length_m=LENGTH_M, seed=3)
    x0, x1, y0, y1 = -140.0, LENGTH_M + 140.0, -110.0, 110.0  # the route buffered by the 100 m rays
    z = dsm_from_scene(street, x0, x1, y0, y1) + ORIGIN[2]
    write_tif(root / "dsm.tif", z, from_origin(ORIGIN[0] + x0, ORIGIN[1] + y1, 1.0, 1.0), crs=CRS)
    (root / "tle").mkdir(exist_ok=True)
    names = []
    for f in sorted((REPO / "sample_projects" / "urban_canyon" / "tle").glob("*.txt")):
        shutil.copy(f, root / "tle" / f.name)
        names.append(f"tle/{f.name}")
    route = [[ORIGIN[0] - 30.0, ORIGIN[1]], [ORIGIN[0] + LENGTH_M + 60.0, ORIGIN[1]]]
    write_street_project(
        root, name="berlin_street", crs=CRS, route_xy_m=route, elements=names,
        description="The test street ray-cast in open3d, 110 m, moved to Berlin (UTM 33N); not a bundled sample.",
        forecast={"max_distance_m": 100.0, "start_utc": datetime(2022, 2, 4, 6, tzinfo=UTC),
                  "end_utc": datetime(2022, 2, 4, 18, tzinfo=UTC), "step_s": 600, "margin_m": 10.0},
        segment={"id": "seg-a", "start_m": SEGMENT[0], "end_m": SEGMENT[1], "source": "manual"})
    day = datetime(2022, 2, 4, tzinfo=UTC)
    local_end = SEGMENT[1] - 30.0 + 12.0
    frames, fixes, truth, _, _ = make_drive(street, 0.0, local_end, 0.5, good_until_m=14.0, good_from_m=local_end - 14.0)
    write_drive(root / "drives" / "mapping.mcap", frames, fixes, truth, day.replace(hour=10, minute=15))
    frames, fixes, truth, _, _ = make_drive(street, 1.3, local_end - 2.0, 2.0, lateral_m=-0.6, good_until_m=12.0,
                                            good_from_m=local_end - 14.0, seed=5)
    write_drive(root / "drives" / "qa.mcap", frames, fixes, truth, day.replace(hour=14, minute=40))
    print(f"wrote {root}: DSM {z.shape[1]}x{z.shape[0]} m, segment {SEGMENT[0]:g}-{SEGMENT[1]:g} m")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "/tmp/qa_street")
