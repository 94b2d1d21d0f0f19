"""Thrust map (4.1) and inverse, hover-thrust estimate, height law (3.26)."""

import numpy as np
import pytest

from guidance.height import HeightController, HoverThrustEstimator, ThrustMap
from guidance.inversion import G_MPS2
from guidance.params import HeightParams


@pytest.mark.parametrize("c", [0.1, 0.3, 0.5, 0.77, 1.0])
def test_quadratic_map_inverse_round_trip(c):
    m = ThrustMap()
    f = m.force(c)
    assert f == pytest.approx(23.133 * c * c + 21.646 * c - 0.492)  # (4.1)
    assert m.command(f) == pytest.approx(c)


def test_inverse_clips_to_unit_range():
    m = ThrustMap()
    assert m.command(1e6) == 1.0 and m.command(-1e6) == 0.0


@pytest.mark.parametrize("kind", ["linear", "quadratic"])
def test_hover_estimate_converges_to_the_true_hover_command(kind):
    tm = ThrustMap(kind=kind)
    true_hover = 0.42
    est = HoverThrustEstimator(tm, 0.6, tau_s=1.0)
    rng = np.random.default_rng(1)
    for _ in range(2000):
        c = true_hover + rng.normal(0, 0.03)
        fz = G_MPS2 * tm.force(c) / tm.force(true_hover) + rng.normal(0, 0.3)
        est.update(0.01, c, fz)
    assert est.hover == pytest.approx(true_hover, abs=0.01)
    # And the normalized command for 1 g is then the hover command.
    assert est.normalized(G_MPS2) == pytest.approx(est.hover, abs=1e-9)


def test_hover_estimator_ignores_ground_contact():
    est = HoverThrustEstimator(ThrustMap(kind="linear"), 0.5, tau_s=1.0)
    for _ in range(100):
        est.update(0.01, 0.5, 0.0)  # motors spinning, no specific force: on the ground / free fall
    assert est.hover == 0.5


def test_height_pid_climbs_when_low_and_climb_rate_maps_like_ardupilot():
    h = HeightController(HeightParams())
    assert h.update(0.02, 10.0, 8.0, 0.0, 0.0) > 0
    assert h.update(0.02, 10.0, 12.0, 0.0, 0.0) < 0
    assert h.climb_rate_to_thrust(0.0) == 0.5
    assert h.climb_rate_to_thrust(100.0) == 1.0 and h.climb_rate_to_thrust(-100.0) == 0.0
    assert h.climb_rate(5.0, 5.0, -0.4) == pytest.approx(-0.4)
    # a deck rising at 0.5 m/s: 0.4 m/s down onto it is 0.1 m/s up for the vehicle
    assert h.climb_rate(5.0, 5.0, -0.4, 0.5) == pytest.approx(0.1)
    assert h.climb_rate(5.0, 5.0, -0.4, float("nan")) == pytest.approx(-0.4)
