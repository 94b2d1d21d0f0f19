"""Descent ramp (thesis 3.4 "Descent"): ramp while aligned, freeze above the threshold, patience."""

import dataclasses

import pytest

from guidance.params import TrackingParams
from guidance.tracking import DescentRamp


def test_ramps_at_the_descent_rate_while_aligned_and_freezes_above():
    r = DescentRamp(TrackingParams(), z_cmd_m=10.0)
    for _ in range(50):
        r.update(0.02, horiz_err_m=0.1, height_m=8.0)
    assert r.z_cmd_m == pytest.approx(10.0 - 0.4 * 1.0)
    z = r.z_cmd_m
    for _ in range(50):
        r.update(0.02, horiz_err_m=0.5, height_m=8.0)
    assert r.frozen and r.z_cmd_m == z


def test_tighter_threshold_near_the_pad():
    p = dataclasses.replace(TrackingParams(), descent_error_low_m=0.08, low_height_m=1.5)
    r = DescentRamp(p, z_cmd_m=2.0)
    r.update(0.02, horiz_err_m=0.15, height_m=3.0)
    assert not r.frozen  # 0.15 < 0.30 up high
    r.update(0.02, horiz_err_m=0.15, height_m=1.0)
    assert r.frozen  # but not < 0.08 near the pad


def test_patience_relaxes_a_stalled_descent_and_zero_patience_never_does():
    stuck = DescentRamp(TrackingParams(), z_cmd_m=5.0)  # thesis behaviour: freezes forever
    patient = DescentRamp(dataclasses.replace(TrackingParams(), descent_patience_s=5.0), z_cmd_m=5.0)
    for _ in range(1000):  # 20 s at 0.45 m error
        stuck.update(0.02, horiz_err_m=0.45, height_m=4.0)
        patient.update(0.02, horiz_err_m=0.45, height_m=4.0)
    assert stuck.z_cmd_m == 5.0
    assert patient.z_cmd_m < 5.0
