"""availability-map (issue 14, Deliver 2+3): a valid COG, identical on a LocalCluster and on a real
`dask scheduler` + `dask worker` cluster, resumable, and a clear error for an unreachable scheduler."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import rasterio
from rio_cogeo.cogeo import cog_validate

from geoloc_studio.cli.main import main
from geoloc_studio.forecast.region import BANDS, availability_map
from geoloc_studio.scale.cluster import ClusterError, open_client
from scale_fixtures import TLE, X0, Y0, city_dsm, settings

BBOX = (X0 + 150, Y0 + 150, X0 + 350, Y0 + 350)


def read_bands(path):
    with rasterio.open(path) as ds:
        return ds.read(), ds.descriptions, ds.profile


@pytest.fixture(scope="module")
def city(tmp_path_factory):
    return city_dsm(tmp_path_factory.mktemp("city"))


@pytest.fixture(scope="module")
def local_run(city, tmp_path_factory):
    out = tmp_path_factory.mktemp("local") / "map.tif"
    summary = availability_map([city], TLE, BBOX, 10.0, out, settings(), tile_cells=8, workers=1)
    return out, summary


def test_cog_is_valid_with_bands_and_nodata_on_buildings(local_run, city):
    out, s = local_run
    valid, errors, _ = cog_validate(str(out))
    assert valid, errors
    bands, descriptions, profile = read_bands(out)
    assert descriptions == BANDS and profile["count"] == 4 and profile["dtype"] == "float32"
    assert bands.shape == (4, 20, 20) and s.tiles == 9 and s.cols == s.rows == 20
    street = np.isfinite(bands[1])
    with rasterio.open(city) as ds:  # the DSM at each cell centre: buildings are nodata, open ground is not
        xs = BBOX[0] + 5 + 10 * np.arange(20)
        ys = BBOX[3] - 5 - 10 * np.arange(20)
        gx, gy = np.meshgrid(xs, ys)
        z = np.array([v[0] for v in ds.sample(zip(gx.ravel(), gy.ravel()))]).reshape(20, 20)
    assert (street == (z <= 10.0 + 1.0)).all() and 0 < street.sum() < 400
    assert s.street_cells == street.sum() and s.street_km2 == pytest.approx(street.sum() * 100 / 1e6)
    assert ((bands[1][street] >= 0) & (bands[1][street] <= 1)).all()
    assert (bands[0][street] >= 0).all() and ((bands[2][street] > 0) & (bands[2][street] <= 1)).all()
    assert set(np.unique(bands[3][street])) <= {0.0, 1.0}


@pytest.fixture
def dask_cluster(tmp_path):
    """A real scheduler and two one-thread workers, on 127.0.0.1 only, stopped afterwards."""
    dask = shutil.which("dask", path=str(Path(sys.executable).parent))
    sched_file = tmp_path / "scheduler.json"
    procs = [subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                               "--scheduler-file", str(sched_file)], stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)]
    try:
        for _ in range(600):
            if sched_file.exists() and sched_file.stat().st_size:
                break
            time.sleep(0.1)
        address = json.loads(sched_file.read_text())["address"]
        procs.append(subprocess.Popen([dask, "worker", address, "--nworkers", "2", "--nthreads", "1", "--host",
                                       "127.0.0.1", "--no-dashboard"], stdout=subprocess.DEVNULL,
                                      stderr=subprocess.DEVNULL))
        from distributed import Client

        with Client(address, timeout=60) as c:
            c.wait_for_workers(2, timeout=120)
        yield address
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in reversed(procs):
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()


def test_identical_on_an_external_cluster(local_run, city, dask_cluster, tmp_path):
    out, _ = local_run
    ext = tmp_path / "ext.tif"
    s = availability_map([city], TLE, BBOX, 10.0, ext, settings(), tile_cells=8, scheduler=dask_cluster)
    assert s.workers == 2
    a, _, _ = read_bands(out)
    b, _, _ = read_bands(ext)
    assert a.tobytes() == b.tobytes()


def test_interrupted_run_resumes(local_run, city, tmp_path):
    out, _ = local_run
    again = tmp_path / "again.tif"
    seen = []

    def stop_after_three(p):
        seen.append(p.done)
        if p.done == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        availability_map([city], TLE, BBOX, 10.0, again, settings(), tile_cells=8, workers=1,
                         progress=stop_after_three)
    assert not again.exists() and len(list(Path(f"{again}.parts").glob("*.npz"))) >= 3
    s = availability_map([city], TLE, BBOX, 10.0, again, settings(), tile_cells=8, workers=1)
    assert s.tiles_resumed >= 3 and s.tiles == 9
    assert read_bands(again)[0].tobytes() == read_bands(out)[0].tobytes()
    assert not Path(f"{again}.parts").exists()
    # other settings never reuse those parts
    (tmp_path / "x.tif.parts").mkdir()
    s2 = availability_map([city], TLE, BBOX, 10.0, tmp_path / "x.tif", settings(clock_model="single"), tile_cells=8,
                          workers=1)
    assert s2.tiles_resumed == 0


def test_unreachable_scheduler_is_a_clear_error(monkeypatch):
    import geoloc_studio.scale.cluster as cluster

    monkeypatch.setattr(cluster, "CONNECT_TIMEOUT_S", 2.0)
    with (pytest.raises(ClusterError, match=r"cannot reach the dask scheduler at tcp://127.0.0.1:9 within 2 s"),
          open_client(scheduler="tcp://127.0.0.1:9")):
        pass


def test_command(city, tmp_path, capsys):
    out = tmp_path / "cli.tif"
    code = main(["availability-map", "--dsm", str(city), "--tle", *map(str, TLE), "--bbox",
                 ",".join(str(v) for v in BBOX), "--spacing-m", "25", "--start", "2022-02-04T09:00:00Z", "--end",
                 "2022-02-04T10:00:00Z", "--step-s", "1800", "--max-distance-m", "100", "--azimuth-step-deg", "10",
                 "--workers", "1", "-o", str(out)])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert "Cloud-Optimised GeoTIFF, 8 x 8 cells of 25 m, 4 bands" in captured.out
    assert "1/1 tiles (100 %)" in captured.err
    assert main(["availability-map", "--dsm", str(city), "--tle", str(TLE[0]), "--bbox", "1,2,3", "-o",
                 str(out)]) == 2
    assert main(["availability-map", "--dsm", str(city), "--tle", str(TLE[0]), "--bbox", "0,0,10,10", "-o",
                 str(out)]) == 1
    assert "does not overlap the box" in capsys.readouterr().err
