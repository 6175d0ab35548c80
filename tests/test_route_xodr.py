"""The OpenDRIVE route importer plugin (issue 14, Deliver 7b), installed on its own."""

from __future__ import annotations

import math

import numpy as np
import pytest

from geoloc_studio import plugins
from geoloc_studio.errors import InputError
from geoloc_studio.route import read_route

XODR = """<?xml version="1.0" encoding="UTF-8"?>
<OpenDRIVE>
  <header revMajor="1" revMinor="6" name="test">
    <geoReference><![CDATA[+proj=utm +zone=30 +datum=WGS84 +units=m +no_defs]]></geoReference>
    <offset x="440000" y="4790000" z="0" hdg="0"/>
  </header>
  <road id="7" name="Main" length="{total}" junction="-1">
    <planView>
      <geometry s="0" x="0" y="0" hdg="0" length="100"><line/></geometry>
      <geometry s="100" x="100" y="0" hdg="0" length="{arc}"><arc curvature="0.02"/></geometry>
      <geometry s="{s2}" x="150" y="50" hdg="{half_pi}" length="30"><spiral curvStart="0" curvEnd="-0.02"/></geometry>
    </planView>
  </road>
  <road id="8" name="Side" length="40" junction="-1">
    <planView>
      <geometry s="0" x="0" y="-20" hdg="0" length="40">
        <paramPoly3 aU="0" bU="40" cU="0" dU="0" aV="0" bV="0" cV="0" dV="0" pRange="normalized"/>
      </geometry>
    </planView>
  </road>
</OpenDRIVE>
"""


def write(tmp_path, text=None):
    arc = 50 * math.pi / 2
    path = tmp_path / "town.xodr"
    path.write_text(text or XODR.format(total=130 + arc, arc=arc, s2=100 + arc, half_pi=math.pi / 2))
    return path


def test_registered_without_import():
    assert "xodr" in [p.name for p in plugins.installed()[plugins.ROUTE_IMPORTERS]]


def test_reference_line_geometry(tmp_path):
    from geoloc_route_xodr import read_xodr

    parts, crs = read_xodr(write(tmp_path), "Main")
    xy = parts[0] - (440000, 4790000)
    assert crs.to_epsg() == 32630 or "utm" in crs.to_proj4()
    seg = np.hypot(*np.diff(xy, axis=0).T)
    assert seg.sum() == pytest.approx(130 + 50 * math.pi / 2, abs=0.02)  # chords of 0.5 m on a 50 m radius
    i = int(np.argmin(np.abs(np.cumsum(np.r_[0, seg]) - (100 + 50 * math.pi / 2))))
    assert xy[i] == pytest.approx([150.0, 50.0], abs=0.01)  # the quarter circle ends where the spiral starts
    # the clothoid leaves heading north and bends right; Fresnel series with theta = k s^2 / (2 L)
    a = 0.02 / (2 * 30)
    assert xy[-1, 0] - 150 == pytest.approx(a * 30**3 / 3 - a**3 * 30**7 / 42, abs=0.002)
    assert xy[-1, 1] - 50 == pytest.approx(30 - a**2 * 30**5 / 10 + a**4 * 30**9 / 216, abs=0.002)


def test_read_route_through_the_plugin(tmp_path):
    line = read_route(write(tmp_path), layer="8", crs="EPSG:32630")
    assert line.length_m == pytest.approx(40.0, abs=1e-6)
    assert line.xy_m[0] == pytest.approx([440000, 4789980], abs=1e-6)


def test_bad_files_name_the_problem(tmp_path):
    with pytest.raises(InputError, match="no road with id or name 'nope'"):
        read_route(write(tmp_path), layer="nope", crs="EPSG:32630")
    local = XODR.replace("<geoReference><![CDATA[+proj=utm +zone=30 +datum=WGS84 +units=m +no_defs]]></geoReference>", "")
    with pytest.raises(InputError, match="no <geoReference>"):
        read_route(write(tmp_path, local.format(total=1, arc=1, s2=1, half_pi=1)), crs="EPSG:32630")
    with pytest.raises(InputError, match="not valid OpenDRIVE XML"):
        read_route(write(tmp_path, "<OpenDRIVE><road>"), crs="EPSG:32630")
