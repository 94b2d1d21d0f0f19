"""The simulated autopilot's attitude estimate (what ATTITUDE_QUATERNION reports) in manoeuvring flight.

Roll / pitch must stay as good as a GPS-aided EKF2 / EKF3 keeps them (< 1 deg p95, < 3 deg max)
through sustained banked accelerations and turns in the thesis world (wind, gusts, disturbance,
GPS 10 Hz), while yaw keeps the magnetometer bias of (2.22).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sitl.autopilot import Autopilot
from sitl.autopilot.core import TM_PITCH_RATE_IGNORE, TM_ROLL_RATE_IGNORE, TM_YAW_RATE_IGNORE
from sitl.autopilot.params import default_params
from sitl.scenario import load_scenario
from sitl.world import World

RATES_IGNORED = TM_ROLL_RATE_IGNORE | TM_PITCH_RATE_IGNORE | TM_YAW_RATE_IGNORE
SEED = 1  # magnetometer bias about 12 deg: a yaw error that would leak into tilt


def _grav_q(q) -> np.ndarray:
    """E up axis in body axes: what roll / pitch determine (yaw-free)."""
    w, x, y, z = q
    return np.array((2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)))


def _yaw(q) -> float:
    w, x, y, z = q
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def _target(yaw_deg: float, roll_deg: float = 0.0, pitch_deg: float = 0.0) -> Rotation:
    return Rotation.from_euler("ZYX", [math.radians(yaw_deg), math.radians(pitch_deg), math.radians(roll_deg)])


def _fly_manoeuvres(params=None, scenario=None):
    """Thesis world, hold 12 s, then OFFBOARD: 15 deg bank 4 s, reverse 15 deg bank 4 s, 15 deg pitch
    while yawing 90 deg in 5 s (a banked turn), then level. Returns per-step (tilt err, yaw err,
    true tilt, mag bias), all in degrees, for the offboard part."""
    w = World(scenario or load_scenario("thesis"), SEED)
    ap = Autopilot(w, "px4", params)
    ht = w.hover_thrust_norm
    ap.step(12.0)  # holding on its own estimate
    yaw0 = math.degrees(ap.nav_est.yaw())
    k15 = ht / math.cos(math.radians(15.0))  # keep height while banked
    plan = [(0.5, lambda t: _target(yaw0), ht)]
    plan += [(4.0, lambda t: _target(yaw0, roll_deg=15.0), k15)]
    plan += [(4.0, lambda t: _target(yaw0, roll_deg=-15.0), k15)]
    plan += [(5.0, lambda t: _target(yaw0 + 18.0 * t, pitch_deg=15.0, roll_deg=8.0), k15)]
    plan += [(3.0, lambda t: _target(yaw0 + 90.0), ht)]
    rows = []
    rate = 50.0
    offboard = False
    for dur, att, thrust in plan:
        t0 = ap.t_s
        for _ in range(int(round(dur * rate))):
            ap.on_attitude_target(att(ap.t_s - t0), thrust, type_mask=RATES_IGNORED)
            if not offboard:
                offboard = bool(ap.request_mode("OFFBOARD")) if ap.setpoint_stream_ok() else False
            ap.step(1.0 / rate)
            if offboard:
                qe, qt = ap.nav_est.q, tuple(float(v) for v in w.body.q)
                c = float(np.clip(_grav_q(qe) @ _grav_q(qt), -1.0, 1.0))
                dyaw = math.remainder(_yaw(qe) - _yaw(qt), 2.0 * math.pi)
                true_tilt = math.acos(max(-1.0, min(1.0, _grav_q(qt)[2])))
                rows.append((math.degrees(math.acos(c)), math.degrees(dyaw), math.degrees(true_tilt),
                             math.degrees(w.mag.bias_now)))
    assert offboard and ap.mode.name == "OFFBOARD"
    assert w.touchdown is None
    return np.array(rows), ap


def test_tilt_error_small_through_banked_accelerations_and_a_turn():
    d, ap = _fly_manoeuvres()
    assert np.percentile(d[:, 2], 90) > 12.0  # it really manoeuvred (and accelerated hard)
    tilt_err = d[:, 0]
    assert np.percentile(tilt_err, 95) < 1.0
    assert tilt_err.max() < 3.0


def test_yaw_keeps_the_magnetometer_bias_while_tilt_is_right():
    d, ap = _fly_manoeuvres()
    bias = d[:, 3]
    assert np.abs(bias).mean() > 8.0  # the seed has a large magnetometer bias (deg)
    # the reported yaw is off by about the magnetometer bias (not corrected from GPS) ...
    assert np.median(np.abs(d[:, 1] - bias)) < 2.5
    assert np.median(np.abs(d[:, 1])) > 0.8 * np.median(np.abs(bias))
    # ... and that yaw error does not leak into roll / pitch
    assert np.percentile(d[:, 0], 95) < 1.0


def test_the_case_defeats_accelerometer_levelling_alone():
    """Without GPS-velocity aiding (the old filter's failure) the same flight errs by degrees,
    so the bound above is a real test of the aiding."""
    p = default_params("px4")
    p = dataclasses.replace(p, nav=dataclasses.replace(p.nav, att_vel_kp=0.0, accel_gate_frac=1.0))
    d, _ = _fly_manoeuvres(p)
    assert d[:, 0].max() > 3.0


def test_delayed_gps_is_fused_against_the_delayed_state():
    """A receiver with 0.2 s latency (GpsConfig.delay_s) and the matching EKF2_GPS_DELAY-like
    parameter: the tilt bound still holds (velocity compared with the observer 0.2 s ago)."""
    sc = load_scenario("thesis").with_settings({"sensors.gps.delay_s": 0.2})
    p = default_params("px4")
    p = dataclasses.replace(p, nav=dataclasses.replace(p.nav, gps_delay_s=0.2))
    d, _ = _fly_manoeuvres(p, sc)
    assert np.percentile(d[:, 0], 95) < 1.0
    assert d[:, 0].max() < 3.0


@pytest.mark.parametrize("gap_s", [3.0])
def test_gps_loss_falls_back_to_levelling_and_recovers(gap_s):
    """With no GPS velocity the estimate levels on gravity (stays bounded in hold), and aiding
    resumes cleanly when fixes come back."""
    w = World(load_scenario("thesis"), SEED)
    ap = Autopilot(w, "px4")
    ap.step(8.0)
    est = ap.nav_est
    real_on_gps = est.on_gps
    t_cut = ap.t_s
    est.on_gps = lambda t, p, v: None if t < t_cut + gap_s else real_on_gps(t, p, v)
    errs = []
    for _ in range(int((gap_s + 6.0) * 50)):
        ap.step(0.02)
        c = float(np.clip(_grav_q(est.q) @ _grav_q(tuple(float(v) for v in w.body.q)), -1.0, 1.0))
        errs.append(math.degrees(math.acos(c)))
    errs = np.array(errs)
    assert errs.max() < 5.0
    assert np.percentile(errs[-100:], 95) < 1.0  # aided again
