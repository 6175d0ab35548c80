"""Render the sample projects' pictures for docs/sample-projects.md (``python -m geoloc_samples._docs_images``)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import rasterio

from geoloc_samples import urban_canyon as uc
from geoloc_samples.quicklook import render_png


def main(root: str | Path = ".") -> None:
    root = Path(root)
    img = root / "docs" / "img"
    ucp = root / "sample_projects" / "urban_canyon"
    city = uc.build_city()
    marks = [((lg.start[0] + lg.end[0]) / 2, (lg.start[1] + lg.end[1]) / 2, lg.name)
             for lg, _, _ in uc.leg_chainages(city) if lg.kind != "square"]
    render_png(ucp / "dsm.tif", img / "urban_canyon.png", city.route_xy_m, ucp / "dtm.tif", max_px=700, marks=marks)
    x0, y0 = uc.ORIGIN_XY_M
    render_png(ucp / "dsm.tif", img / "urban_canyon_canyons.png", city.route_xy_m, ucp / "dtm.tif", max_px=600,
               window=(x0 + 850, y0 + 950, x0 + 1450, y0 + 1550))
    bp = root / "sample_projects" / "bilbao"
    xy = np.array(json.loads((bp / "route.geojson").read_text())["features"][0]["geometry"]["coordinates"])
    render_png(bp / "dsm.tif", img / "bilbao.png", xy, bp / "dtm.tif", max_px=700)
    with rasterio.open(bp / "dsm.tif") as src:
        tr = src.transform
    window = (tr.c + 600 * tr.a, tr.f + 1120 * tr.e, tr.c + 1080 * tr.a, tr.f + 400 * tr.e)
    render_png(bp / "dsm.tif", img / "bilbao_route.png", xy, bp / "dtm.tif", max_px=700, window=window)


if __name__ == "__main__":
    main()
