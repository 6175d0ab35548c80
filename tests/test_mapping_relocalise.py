"""The relocalisation prior: the tighter of the last pose (widening with its age) and the
nearest fix that has a position (widening with its sigma); no-fix epochs are never priors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from geoloc_studio.mapping.relocalise import RelocConfig, prior_for

CFG = RelocConfig(search_radius_m=35.0, max_speed_m_s=15.0, max_search_radius_m=150.0)


def test_recent_pose_beats_a_poor_fix():
    fix_t, fix_xy, sig = np.array([100.0]), np.array([[10.0, 0.0]]), np.array([4.0])
    prior, r = prior_for(100.2, (100.0, np.array([1.0, 2.0, 3.0])), fix_t, fix_xy, sig, CFG)
    assert prior.tolist() == [1.0, 2.0] and r == pytest.approx(35.0 + 15.0 * 0.2)


def test_rtk_fix_beats_an_old_pose_and_radius_grows_with_age():
    fix_t, fix_xy, sig = np.array([110.0]), np.array([[50.0, 5.0]]), np.array([0.02])
    prior, r = prior_for(110.0, (100.0, np.array([1.0, 2.0, 3.0])), fix_t, fix_xy, sig, CFG)
    assert prior.tolist() == [50.0, 5.0] and r == pytest.approx(35.06)
    # no fix near in time: the old pose with a radius grown by 15 m/s x 5 s
    prior, r = prior_for(105.0, (100.0, np.array([1.0, 2.0, 3.0])), np.zeros(0), np.zeros((0, 2)), np.zeros(0), CFG)
    assert prior.tolist() == [1.0, 2.0] and r == pytest.approx(110.0)


def test_no_usable_prior_searches_everything():
    assert prior_for(100.0, None, np.zeros(0), np.zeros((0, 2)), np.zeros(0), CFG) == (None, math.inf)
    # a pose 20 s old would need a 335 m radius: the whole pack instead
    assert prior_for(120.0, (100.0, np.zeros(3)), np.zeros(0), np.zeros((0, 2)), np.zeros(0), CFG) == (None, math.inf)
