"""A project's [network] and [region] (issue 14, Deliver 3): run from the CLI without NETWORK /
--bbox, and from the app's Jobs tab (shift+n, shift+a) on a real LocalCluster with tiles done /
total, rate and ETA shown, the outputs written under exports/."""

from __future__ import annotations

import json

import pytest
import rasterio

from app_fixtures import make_small_project
from geoloc_studio.cli.main import main
from geoloc_studio.project import Project

REGION = "[region]\nbbox = [531750, 181350, 531850, 181450]\nspacing_m = 25\n"


def _with_sections(folder, network=True, region=True):
    make_small_project(folder)
    text = (folder / "project.toml").read_text()
    text += ('\n[network]\npath = "route.geojson"\n' if network else "") + ("\n" + REGION if region else "")
    (folder / "project.toml").write_text(text)
    return folder


def test_sections_are_checked(tmp_path):
    from geoloc_studio.project.model import NetworkSettings, RegionSettings
    from geoloc_studio.project.schema import ValidationError

    with pytest.raises(ValidationError, match="xmin < xmax"):
        RegionSettings(bbox=[10, 0, 5, 8])
    with pytest.raises(ValidationError, match="must be > 0"):
        NetworkSettings(path="roads.gpkg", tile_m=0)
    model = Project.load(_with_sections(tmp_path / "p")).model
    assert model.network.path == "route.geojson" and model.region.bbox == [531750, 181350, 531850, 181450]


def test_cli_without_network_or_bbox_needs_the_sections(tmp_path, capsys):
    root = make_small_project(tmp_path / "p")
    assert main(["forecast-network", "--project", str(root), "-o", str(tmp_path / "n.gpkg")]) != 0
    assert "no [network] section" in capsys.readouterr().err
    assert main(["availability-map", "--project", str(root), "-o", str(tmp_path / "r.tif")]) != 0
    assert "no [region] section" in capsys.readouterr().err
    assert main(["forecast-network", "-o", str(tmp_path / "n.gpkg"), "--dsm", str(root / "dsm.tif")]) != 0
    assert "give a NETWORK file" in capsys.readouterr().err
    assert not (tmp_path / "n.gpkg").exists() and not (tmp_path / "r.tif").exists()


@pytest.mark.asyncio
async def test_app_runs_the_projects_network_and_region(tmp_path):
    from app_fixtures import open_and_wait, wait_until
    from geoloc_studio.app.studio import GeolocApp

    root = _with_sections(tmp_path / "p")
    app = GeolocApp(root)
    messages: list[str] = []

    def ended(n: int):
        def check() -> bool:
            messages.extend(j.message for j in app.session.jobs.values())
            return sum(j.status in ("done", "failed", "cancelled") for j in app.session.jobs.values()) >= n
        return check

    async with app.run_test(size=(160, 50)) as pilot:
        await open_and_wait(pilot, checks=False)
        await pilot.press("6", "N")
        await wait_until(pilot, ended(1), 600, "the network run")
        await pilot.press("A")
        await wait_until(pilot, ended(2), 600, "the region run")
        await pilot.pause(0.2)
        net, reg = sorted(app.session.jobs.values(), key=lambda j: j.id)
        assert (net.status, net.segment_id, net.drive) == ("done", "road network", "local cluster"), net.error
        assert (reg.status, reg.segment_id) == ("done", "region map"), reg.error
        assert any("tiles (100 %)" in m and "tiles/min, ETA" in m for m in messages), messages
        assert "edges" in net.message and "exports/network.gpkg" in net.message
        assert "street cells" in reg.message and "exports/availability.tif" in reg.message
        assert "street cells" in str(app.main.query_one("#job-numbers").render())
    doc = json.loads((root / "exports" / "network.json").read_text())
    assert doc["totals"]["edges"] >= 1 and doc["totals"]["length_m"] > 3000  # the 3.2 km route as a network
    assert f"{doc['totals']['edges']} edges" in net.message
    with rasterio.open(root / "exports" / "availability.tif") as ds:
        assert (ds.width, ds.height, ds.count) == (4, 4, 4)
    assert not list((root / "exports").glob("*.parts"))  # assembled and cleaned up
