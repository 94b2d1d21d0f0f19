"""Search patterns of the acquisition stage, and the pursuit reason when the target outruns us."""

import dataclasses

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from estimation.measurements import AttitudeSample, ImuSample, Phase, TargetGpsSample, VehicleNavSample
from guidance.acquisition import expanding_square, pattern_radius_length, spiral
from guidance.lander import Lander
from guidance.params import LanderConfig


def test_expanding_square_legs_grow_1_1_2_2_3_3():
    s = 2.0
    corners = [expanding_square(d, s) for d in (2, 4, 8, 12, 18, 24)]
    assert np.allclose(corners, [[2, 0], [2, 2], [-2, 2], [-2, -2], [4, -2], [4, 4]])


@pytest.mark.parametrize("f", [expanding_square, spiral])
def test_patterns_start_at_the_reference_and_move_continuously(f):
    assert np.allclose(f(0.0, 3.0), 0.0)
    pts = np.array([f(d, 3.0) for d in np.linspace(0.0, 200.0, 4001)])
    steps = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    assert steps.max() <= 0.05 + 1e-6  # moves no faster than its arc length (the search speed)
    assert np.linalg.norm(pts[-1]) > 10.0  # and it expands


def test_pattern_restart_length_reaches_the_radius():
    L = pattern_radius_length("spiral", 3.0, 15.0)
    assert np.linalg.norm(spiral(L, 3.0)) == pytest.approx(15.0, rel=0.05)


@pytest.mark.parametrize("adapt", [False, True])
def test_lander_says_when_it_cannot_outrun_the_target(adapt):
    cfg = LanderConfig()
    cfg = dataclasses.replace(cfg, rendezvous=dataclasses.replace(cfg.rendezvous, adapt_speed=adapt))
    L = Lander(cfg)
    L.on_attitude(AttitudeSample(0.0, Rotation.identity(), np.zeros(3)))
    L.on_imu(ImuSample(0.0, np.array([0, 0, 9.8]), np.zeros(3)))
    L.on_nav(VehicleNavSample(0.0, np.array([0.0, 0.0, 10.0]), np.zeros(3)))
    L.on_target_gps(TargetGpsSample(0.0, np.array([50.0, 0.0, 0.0]), np.array([10.0, 0.0, 0.0])))
    ok, why = L.start(0.0)
    assert ok and L.phase == Phase.RENDEZVOUS
    if adapt:
        # Adapted: 90 % of the 10.2 m/s the 30 deg tilt limit sustains (guidance/envelope.py) is 9.2 m/s,
        # short of 10 m/s, so the approach spends the whole envelope and closes slowly at 0.2 m/s:
        # an intercept (3.4) ~220 s away, not a pursuit that never closes.
        assert "intercept" in why and "pursuing" not in why, why
        t_r = float(why.split("t_r ")[1].split(" s")[0])
        assert 150.0 < t_r < 300.0, why
    else:
        assert "v_m 6.0 m/s <= target speed 10.0 m/s" in why and "pursuing" in why
    sp = L.step(0.02)
    assert sp.active and sp.pitch_rad > 0  # flying east (forward for yaw 0) after the target
    if adapt:
        assert L.status()["v_m_mps"] == pytest.approx(10.2, abs=0.05)
