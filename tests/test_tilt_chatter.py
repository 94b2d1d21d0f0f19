"""Chatter (issue 12): the tilt command's 1-5 Hz band in DESCENT, its metric, and the derivative filter.

The metric (harness/metrics.tilt_band_rms_deg) on made-up signals, then lockstep landings in the
thesis world: a low-passed derivative (tracking.derivative_lpf_tau_s) cuts the band (the goal, <= 1 deg,
is not met by lander_tuned yet: docs/landing-core.md has the figures).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from guidance.params import load_lander_config
from harness.fly import fly
from harness.metrics import blind_stretch, tilt_band_rms_deg

pytestmark = pytest.mark.timeout(1500)


def _sine(f_hz: float, amp_deg: float, t: np.ndarray) -> np.ndarray:
    return np.radians(amp_deg) * np.sin(2 * math.pi * f_hz * t)


def test_the_band_metric_keeps_1_to_5_hz_and_drops_slow_manoeuvres_and_short_stretches() -> None:
    t = np.arange(0.0, 20.0, 0.02)  # 50 Hz control
    zero = np.zeros_like(t)
    on = np.ones_like(t, dtype=bool)
    assert tilt_band_rms_deg(t, _sine(2.0, 4.0, t), zero, on) == pytest.approx(4.0 / math.sqrt(2), rel=0.1)
    assert tilt_band_rms_deg(t, zero, _sine(3.0, 2.0, t), on) == pytest.approx(2.0 / math.sqrt(2), rel=0.1)
    assert tilt_band_rms_deg(t, _sine(0.1, 10.0, t), zero, on) < 0.3  # a slow lean is not chatter
    assert tilt_band_rms_deg(t, _sine(12.0, 4.0, t), zero, on) < 0.5   # nor the control rate's edge
    short = (t > 5.0) & (t < 6.5)  # 1.5 s: cannot hold the band's 1 Hz period
    assert math.isnan(tilt_band_rms_deg(t, _sine(2.0, 4.0, t), zero, short))
    # only the masked samples count
    sig = np.where(t < 10.0, _sine(2.0, 8.0, t), _sine(2.0, 1.0, t))
    assert tilt_band_rms_deg(t, sig, zero, t >= 11.0) == pytest.approx(1.0 / math.sqrt(2), rel=0.15)


def test_blind_stretch_is_the_time_since_the_last_fix_and_the_estimate_error_grown_over_it() -> None:
    assert blind_stretch(12.0, 10.5, (0.02, 0.0), (0.10, 0.0)) == pytest.approx((1.5, 0.08))
    assert blind_stretch(12.0, 10.5, (0.05, 0.0), (-0.05, 0.0)) == pytest.approx((1.5, 0.10))  # a swing is drift
    assert all(math.isnan(x) for x in blind_stretch(None, 10.5, (0.02, 0.0), (0.1, 0.0)))
    assert blind_stretch(12.0, 12.3, (0.05, 0.0), (0.05, 0.0)) == (0.0, 0.0)  # a fix after contact: not blind


def _tuned(**tracking):
    c = load_lander_config("lander_tuned")
    return dataclasses.replace(c, tracking=dataclasses.replace(c.tracking, **tracking))


def test_the_derivative_filter_is_what_removes_the_chatter() -> None:
    # The thesis's measurement model (2.27: 3 cm noise at any range) is the noisier input: the filter's
    # effect is clearest there.
    with_f = fly("thesis", 2, vision="synthetic", lander_cfg=_tuned(derivative_lpf_tau_s=0.2))
    without = fly("thesis", 2, vision="synthetic", lander_cfg=_tuned(derivative_lpf_tau_s=0.0))
    assert with_f.success and without.success, (with_f.reason, without.reason)
    assert with_f.tilt_cmd_band_rms_deg < 0.7 * without.tilt_cmd_band_rms_deg, \
        (with_f.tilt_cmd_band_rms_deg, without.tilt_cmd_band_rms_deg)
