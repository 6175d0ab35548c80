"""A small city, road network and time window for the network and region tests (real files)."""

from __future__ import annotations

import json
from datetime import UTC, datetime, timedelta
from pathlib import Path

from geoloc_studio.project.model import ForecastSettings
from terrain_fixtures import X0, Y0, block_city, write_tif

ROOT = Path(__file__).resolve().parents[1]
TLE = [ROOT / "sample_projects" / "urban_canyon" / "tle" / f for f in ("gps-ops_2022-02-04.txt", "galileo_2022-02-04.txt")]


def settings(**changes) -> ForecastSettings:
    start = datetime(2022, 2, 4, 9, 0, tzinfo=UTC)
    base = {"start_utc": start, "end_utc": start + timedelta(hours=2), "step_s": 1200, "max_distance_m": 150.0,
            "azimuth_step_deg": 6.0, "constellations": ["gps", "galileo"], "sample_spacing_m": 10.0}
    return ForecastSettings(**{**base, **changes})


def city_dsm(folder: Path, size_m: int = 500) -> Path:
    dsm, _, _, _ = block_city(seed=5, size_m=size_m, n_buildings=90)
    return write_tif(folder / "dsm.tif", dsm.z_m, dsm.transform)


def network_geojson(folder: Path) -> Path:
    """A cross of two streets sharing their middle vertex, a spur from one end, and a separate lane."""
    def line(*pts):
        return {"type": "Feature", "properties": {"name": f"street {len(pts)}", "highway": "residential"},
                "geometry": {"type": "LineString", "coordinates": [[X0 + x, Y0 + y] for x, y in pts]}}
    feats = [line((150, 250), (250, 250), (350, 250)),  # west-east, junction at (250, 250)
             line((250, 150), (250, 250), (250, 350)),  # south-north through it
             line((350, 250), (350, 320)),  # spur from the east end
             line((180, 180), (200, 200), (220, 180), (240, 200))]  # alone
    gj = {"type": "FeatureCollection", "crs": {"type": "name", "properties": {"name": "urn:ogc:def:crs:EPSG::27700"}},
          "features": feats}
    path = folder / "roads.geojson"
    path.write_text(json.dumps(gj))
    return path
