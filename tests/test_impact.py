"""guidance/impact.py: the specific force the thrust does not explain, integrated over a window."""

from __future__ import annotations

import math

import pytest

from guidance.height import HoverThrustEstimator, ThrustMap
from guidance.impact import ImpactDetector, thrust_specific_force_mps2
from guidance.inversion import G_MPS2


def test_the_thrust_share_is_g_at_the_hover_estimate_and_follows_the_thrust_map() -> None:
    hov = HoverThrustEstimator(ThrustMap(kind="linear"), hover=0.5, tau_s=2.0)
    assert thrust_specific_force_mps2(hov, 0.5) == pytest.approx(G_MPS2)
    assert thrust_specific_force_mps2(hov, 0.25) == pytest.approx(0.5 * G_MPS2)
    quad = HoverThrustEstimator(ThrustMap(), hover=0.55, tau_s=2.0)
    assert thrust_specific_force_mps2(quad, 0.55) == pytest.approx(G_MPS2)
    assert 0.0 < thrust_specific_force_mps2(quad, 0.45) < G_MPS2 < thrust_specific_force_mps2(quad, 0.65)
    assert math.isnan(thrust_specific_force_mps2(hov, math.nan))


def test_an_impact_integrates_to_the_velocity_it_stopped_and_leaves_the_window() -> None:
    d = ImpactDetector(window_s=0.2)
    t = 0.0
    for _ in range(50):  # steady flight: the thrust explains the specific force
        t += 0.02
        d.add(t, 0.02, 9.0, 9.0)
    assert d.dv_mps(t) == pytest.approx(0.0)
    for _ in range(2):  # 0.4 m/s stopped over 40 ms
        t += 0.02
        d.add(t, 0.02, 9.0 + 0.4 / 0.04, 9.0)
    assert d.dv_mps(t) == pytest.approx(0.4)
    assert d.dv_mps(t + 0.17) == pytest.approx(0.4)  # both samples still inside the window
    assert d.dv_mps(t + 0.25) == pytest.approx(0.0)  # gone after it


def test_a_thrust_drop_the_rotors_lag_leaves_df_tau_and_bad_samples_are_skipped() -> None:
    """The rule's own error (module doc): the command drops by df, the rotors follow with a first-order
    lag tau, so the specific force stays above the command's for a while: df * tau, one-sided."""
    d = ImpactDetector(window_s=0.3)
    dt, tau, df, f0 = 0.004, 0.05, 4.0, 9.0
    f = f0
    t = 0.0
    for _ in range(int(0.25 / dt)):  # the command steps from f0 to f0 - df at t = 0
        t += dt
        f += (f0 - df - f) * dt / tau
        d.add(t, dt, f, f0 - df)
    assert d.dv_mps(t) == pytest.approx(df * tau, rel=0.1)  # 0.2 m/s: below lander_tuned's 0.25
    d.reset()
    d.add(0.1, 0.02, math.nan, 6.0)
    d.add(0.12, 0.5, 30.0, 6.0)  # a 0.5 s gap: nothing to integrate over
    d.add(0.14, -0.02, 30.0, 6.0)
    assert d.dv_mps(0.14) == 0.0
    d.add(0.16, 0.02, 16.0, 6.0)
    assert d.dv_mps(0.16) == pytest.approx(0.2)
    d.reset()
    assert d.dv_mps(0.16) == 0.0
