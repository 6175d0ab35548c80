"""Deliver 4 of issue 14: the parallel horizon kernel equals the serial one bit for bit; the
`horizon` command's vectorised ground and CSV writer equal the per-point code they replace."""

from __future__ import annotations

import numba
import numpy as np
import pytest

from geoloc_studio.cli.main import main
from geoloc_studio.terrain import horizon_masks, robust_ground_m
from geoloc_studio.terrain.masks_csv import masks_csv_bytes
from terrain_fixtures import X0, Y0, block_city, write_tif


@pytest.fixture(scope="module")
def city():
    dsm, _, _, open_pts = block_city(seed=7, size_m=600, n_buildings=120)
    rng = np.random.default_rng(11)
    pts = np.vstack([open_pts, rng.uniform(180, 420, (270, 2)) + np.array([X0, Y0])])  # open ground and roofs
    return dsm, pts


def test_parallel_kernel_is_bit_identical_to_serial(city):
    dsm, pts = city
    x, y = pts[:300, 0], pts[:300, 1]
    z0 = robust_ground_m(dsm, x, y) + 1.5
    threads = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        serial = horizon_masks(dsm, x, y, z0, 2.0, 400.0, chunk_rays=5000)
        numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
        parallel = horizon_masks(dsm, x, y, z0, 2.0, 400.0, chunk_rays=5000)
    finally:
        numba.set_num_threads(threads)
    assert np.isfinite(serial.horizon_deg).sum() > 0.9 * serial.horizon_deg.size
    assert serial.horizon_deg.tobytes() == parallel.horizon_deg.tobytes()
    assert serial.covered_m.tobytes() == parallel.covered_m.tobytes()


def test_ground_equals_per_point_nanpercentile(city):
    dsm, pts = city
    rng = np.random.default_rng(3)
    # open points, points on roofs, and points by the grid edge and off it (partial / no disc)
    x = np.concatenate([pts[:200, 0], rng.uniform(X0 - 3, X0 + 603, 300), [X0 + 105.5]])
    y = np.concatenate([pts[:200, 1], rng.uniform(Y0 - 3, Y0 + 603, 300), [Y0 + 600 - 105.5]])
    dsm = type(dsm)(dsm.z_m.copy(), dsm.transform, dsm.crs)
    dsm.z_m[100:110, 100:110] = np.nan
    got = robust_ground_m(dsm, x, y)
    cw = dsm.cell_m[0]
    want = []
    for xi, yi in zip(x, y):
        r0, c0 = (int(np.floor(v)) for v in dsm.pixel(xi, yi))
        vals = [dsm.z_m[r, c] for r in range(r0 - 4, r0 + 5) for c in range(c0 - 4, c0 + 5)
                if ((r - r0) * cw) ** 2 + ((c - c0) * cw) ** 2 <= 16 + 1e-9
                and 0 <= r < dsm.z_m.shape[0] and 0 <= c < dsm.z_m.shape[1]]
        vals = np.array([v for v in vals if not np.isnan(v)], np.float32)
        want.append(np.percentile(vals, 10.0) if vals.size >= 49 // 4 else np.nan)
    assert (~np.isnan(got)).sum() > 400 and np.isnan(got).sum() > 0
    np.testing.assert_array_equal(got, np.array(want))


def test_csv_bytes_equal_fstring_rows():
    rng = np.random.default_rng(0)
    h = rng.uniform(-5, 80, (50, 36))
    h[rng.random(h.shape) < 0.1] = np.nan
    ties = [0.0005, -0.0005, 1.0005, 2.0015, -0.0, 0.0, -1e-9, 89.9995, 12.3455, 0.0015]
    h.flat[:len(ties)] = ties
    cov = rng.uniform(0, 500, h.shape)
    cov.flat[:8] = [0.005, 0.015, 1.005, 2.675, 0.0, 500.0, 499.995, 0.125]
    ids = [f"pt-{i}" for i in range(50)]
    az = np.arange(0, 360, 10.0)
    want = "id,azimuth_deg,horizon_deg,covered_m\n" + "".join(
        f"{pid},{a:g},{'' if np.isnan(v) else f'{v:.3f}'},{c:.2f}\n"
        for i, pid in enumerate(ids) for a, v, c in zip(az, h[i], cov[i]))
    assert masks_csv_bytes(ids, az, h, cov) == want.encode()


def test_horizon_command_writes_every_row(tmp_path, city):
    dsm, pts = city
    tif = write_tif(tmp_path / "dsm.tif", dsm.z_m, dsm.transform)
    csv = tmp_path / "pts.csv"
    csv.write_text("id,x,y\n" + "".join(f"a{i},{x},{y}\n" for i, (x, y) in enumerate(pts[:20])))
    assert main(["horizon", str(tif), str(csv), "-o", str(tmp_path / "h.csv"), "--azimuth-step-deg", "4"]) == 0
    rows = (tmp_path / "h.csv").read_text().splitlines()
    assert rows[0] == "id,azimuth_deg,horizon_deg,covered_m" and len(rows) == 1 + 20 * 90
    assert rows[1].startswith("a0,0,") and rows[-1].startswith("a19,356,")


def test_dsm_through_a_gdal_virtual_path(tmp_path, city):
    """Tasks read DSM windows through GDAL: a /vsizip/ path (like /vsicurl/, /vsis3/) is not a local file."""
    import zipfile

    from geoloc_studio.terrain import open_dsm

    dsm, _ = city
    tif = write_tif(tmp_path / "dsm.tif", dsm.z_m, dsm.transform)
    with zipfile.ZipFile(tmp_path / "tiles.zip", "w") as z:
        z.write(tif, "dsm.tif")
    box = (X0 + 100, Y0 + 100, X0 + 300, Y0 + 250)
    with open_dsm(f"/vsizip/{tmp_path}/tiles.zip/dsm.tif") as virtual, open_dsm(tif) as local:
        assert virtual.read(box).z_m.tobytes() == local.read(box).z_m.tobytes()
