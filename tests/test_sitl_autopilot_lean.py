"""ArduPilot's GUIDED lean clip (ANGLE_MAX) on attitude targets; PX4 offboard attitude has none."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sitl.autopilot import Autopilot
from sitl.autopilot.core import TM_PITCH_RATE_IGNORE, TM_ROLL_RATE_IGNORE, TM_YAW_RATE_IGNORE
from sitl.autopilot.lean import clip_lean
from sitl.autopilot.params import default_params
from sitl.scenario import load_scenario
from sitl.world import World

RATES_IGNORED = TM_ROLL_RATE_IGNORE | TM_PITCH_RATE_IGNORE | TM_YAW_RATE_IGNORE


def _q(yaw_deg: float, pitch_deg: float, roll_deg: float) -> tuple[float, float, float, float]:
    x, y, z, w = Rotation.from_euler("ZYX", [yaw_deg, pitch_deg, roll_deg], degrees=True).as_quat()
    return (w, x, y, z)


def _euler(q) -> np.ndarray:
    w, x, y, z = q
    return Rotation.from_quat([x, y, z, w]).as_euler("ZYX", degrees=True)


def test_clip_lean_scales_roll_and_pitch_together_and_keeps_yaw():
    q = _q(70.0, 30.0, 40.0)  # hypot = 50 deg
    yaw, pitch, roll = _euler(clip_lean(q, math.radians(30.0)))
    assert yaw == pytest.approx(70.0, abs=1e-9)
    assert pitch == pytest.approx(18.0, abs=1e-9) and roll == pytest.approx(24.0, abs=1e-9)
    inside = _q(10.0, 10.0, -20.0)
    assert clip_lean(inside, math.radians(30.0)) == inside  # within the limit: untouched


def _steady_tilt_deg(flavour: str, max_tilt_deg: float | None = None) -> float:
    w = World(load_scenario("thesis"), 1)
    params = default_params(flavour)
    if max_tilt_deg is not None:
        params = dataclasses.replace(params, hold=dataclasses.replace(params.hold, max_tilt_deg=max_tilt_deg))
    ap = Autopilot(w, flavour, params)
    ap.step(3.0)
    mode = "OFFBOARD" if flavour == "px4" else "GUIDED_NOGPS"
    target = Rotation.from_euler("ZYX", [ap.nav_est.yaw(), 0.0, math.radians(40.0)])
    engaged = False
    tilts = []
    for k in range(100):  # 2 s at 50 Hz
        ap.on_attitude_target(target, 0.5 if flavour == "ardupilot" else w.hover_thrust_norm, type_mask=RATES_IGNORED)
        if not engaged and ap.setpoint_stream_ok():
            engaged = bool(ap.request_mode(mode))
        ap.step(0.02)
        qw, qx, qy, qz = (float(v) for v in w.body.q)
        tilts.append(math.degrees(math.acos(max(-1.0, min(1.0, 1.0 - 2.0 * (qx * qx + qy * qy))))))
    assert engaged and ap.mode.name == mode
    return float(np.mean(tilts[-25:]))


def test_ardupilot_clips_a_40_deg_target_to_angle_max_px4_does_not():
    assert _steady_tilt_deg("ardupilot", 30.0) == pytest.approx(30.0, abs=1.5)
    assert _steady_tilt_deg("ardupilot", 45.0) == pytest.approx(40.0, abs=1.5)
    assert _steady_tilt_deg("px4") == pytest.approx(40.0, abs=1.5)
