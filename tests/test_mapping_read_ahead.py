"""The georef stage's inputs (the DSM's wall field, the wheel odometry) are read while SfM maps,
on a thread of their own, once; a failure to read them surfaces in the georef stage as before."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from geoloc_studio.errors import InputError
from geoloc_studio.mapping.build import BuildConfig, BuildInputs, GeorefInputs
from geoloc_studio.mapping.georef import GeorefConfig


def _inputs(load_walls, load_odometry):
    return BuildInputs("seg-t", 40.0, 60.0, 10.0, "EPSG:27700", np.zeros((2, 2)), np.zeros(2),
                       {"name": "mapping", "path": "drives/mapping.mcap", "sha256": "0" * 64}, lambda: None,
                       load_walls=load_walls, load_odometry=load_odometry)


def test_started_they_are_read_once_on_their_own_thread():
    reads = []

    def walls():
        reads.append(("walls", threading.current_thread().name))
        return "wall field"

    def odometry():
        reads.append(("odometry", threading.current_thread().name))
        return "odometry track"

    ahead = GeorefInputs(_inputs(walls, odometry), BuildConfig())
    ahead.start()
    ahead.start()  # a second start (a resumed mapping) reads nothing again
    assert ahead.get() == ahead.get() == ("wall field", "odometry track")
    assert reads == [("walls", "georef-inputs"), ("odometry", "georef-inputs")]


def test_not_started_they_are_read_in_the_georef_stage_and_only_what_the_settings_use():
    ahead = GeorefInputs(_inputs(lambda: "wall field", lambda: "odometry track"),
                         BuildConfig(georef=GeorefConfig(wall_shift_sigma_m=0.0, use_odometry=False)))
    assert ahead.get() == (None, None)
    assert GeorefInputs(_inputs(None, None), BuildConfig()).get() == (None, None)  # a project without them


def test_a_failed_read_is_raised_where_the_georef_stage_asks():
    def walls():
        raise InputError("dsm.tif: cannot read", None)

    ahead = GeorefInputs(_inputs(walls, lambda: None), BuildConfig())
    ahead.start()
    with pytest.raises(InputError, match=r"dsm\.tif: cannot read"):
        ahead.get()
