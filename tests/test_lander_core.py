"""The Lander contract: start refusals, phases, abort/hand-back, a closed-loop landing (point-mass world)."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from _lander_pointmass import PointMassWorld
from estimation.measurements import (AttitudeSample, FrameMiss, ImuSample, Phase, TargetGpsSample,
                                     VehicleNavSample)
from guidance.lander import Lander
from guidance.params import LanderConfig


def test_can_start_names_what_is_missing():
    L = Lander(LanderConfig())
    assert L.can_start(0.0) == (False, "no attitude")
    L.on_attitude(AttitudeSample(0.0, Rotation.identity(), np.zeros(3)))
    assert L.can_start(0.0)[1] == "no vehicle position"
    L.on_nav(VehicleNavSample(0.0, np.array([0, 0, 10.0]), np.zeros(3)))
    assert L.can_start(0.0)[1] == "no target GPS"
    L.on_target_gps(TargetGpsSample(0.0, np.array([50.0, 0, 0]), np.zeros(3)))
    assert L.can_start(0.0)[1] == "no IMU"
    L.on_imu(ImuSample(0.0, np.array([0, 0, 9.8]), np.zeros(3)))
    assert L.can_start(0.0) == (True, "ready")
    assert "stale" in L.can_start(5.0)[1]
    ok, why = L.start(0.0)
    assert ok and L.phase == Phase.RENDEZVOUS and "50.0 m from the target" in why
    assert L.can_start(0.01)[0] is False  # already landing


def test_idle_setpoints_are_inactive_and_bad_inputs_do_not_crash():
    L = Lander(LanderConfig())
    L.on_imu(ImuSample(0.0, np.array([np.nan, 0, 0]), np.zeros(3)))
    L.on_nav(VehicleNavSample(float("nan"), np.zeros(3), np.zeros(3)))
    L.on_frame_detections(FrameMiss(0.0))
    sp = L.step(0.0)
    assert sp.active is False and sp.phase == Phase.IDLE
    assert L.attitude_at(0.0) is None and L.predict_p_rel_q0(0.0) is None


def test_unknown_autopilot_is_refused():
    with pytest.raises(ValueError):
        Lander(LanderConfig(), autopilot="betaflight")


@pytest.mark.parametrize("seed", [1, 2])
def test_closed_loop_landing_on_the_moving_pad(seed):
    w = PointMassWorld(seed=seed)
    L = Lander(LanderConfig())
    w.fly(L, t_end=120.0)
    phases = [tr[2] for tr in L.transitions]
    assert phases[0] == Phase.RENDEZVOUS
    for ph in (Phase.ACQUISITION, Phase.TRACKING, Phase.DESCENT, Phase.FINAL):
        assert ph in phases
    err = np.hypot(*(w.pt - w.p)[:2])
    assert err < 0.15, f"touchdown {err:.3f} m from the pad centre"
    assert all(isinstance(tr[3], str) and tr[3] for tr in L.transitions)


def test_abort_climbs_holds_then_hands_back():
    w = PointMassWorld(seed=3, p=np.array([-3.0, 0.0, 3.0]))
    L = Lander(LanderConfig())
    w.fly(L, t_end=60.0, abort_at=8.0)
    trs = L.transitions
    assert (trs[-2][2], trs[-1][2]) == (Phase.ABORT, Phase.IDLE)
    assert trs[-2][3] == "test abort"
    assert w.p[2] > L.cfg.abort.safe_height_m - 1.0
    assert L.step(w.t).active is False


def test_start_is_refused_while_aborting_and_allowed_after_hand_back():
    w = PointMassWorld(seed=3, p=np.array([-3.0, 0.0, 3.0]))
    L = Lander(LanderConfig())
    w.fly(L, t_end=9.0, abort_at=8.0, stop_on=())
    assert L.phase == Phase.ABORT
    ok, why = L.start(w.t)
    assert not ok and "aborting" in why
    w.fly(L, t_end=60.0, start_at=None)
    assert L.phase == Phase.IDLE
    ok, why = L.start(w.t)
    assert ok, why


def test_no_camera_means_the_pad_is_never_acquired_and_search_runs():
    w = PointMassWorld(seed=4, p=np.array([-5.0, 0.0, 10.0]), camera_ok=False)
    L = Lander(LanderConfig())
    w.fly(L, t_end=20.0)
    assert L.phase == Phase.ACQUISITION
    assert L.status().get("searching") == 1.0


def test_pad_lost_low_climbs_and_retries_then_aborts():
    cfg = LanderConfig()
    w = PointMassWorld(seed=5, p=np.array([-2.0, 0.0, 4.0]))
    L = Lander(cfg)
    # Blind the camera whenever the vehicle is below 2.5 m: every descent loses the pad low
    # (above the blind-final height, so the loss is a real one).
    orig = w._capture
    w._capture = lambda t: orig(t) if w.p[2] - w.pt[2] > 2.5 else None
    w.fly(L, t_end=200.0)
    reasons = [tr[3] for tr in L.transitions]
    assert any("lost low" in r and "retry 1/3" in r for r in reasons)
    assert any("retry limit" in r for r in reasons)
    assert L.phase in (Phase.ABORT, Phase.IDLE)


def test_a_control_step_queries_the_estimators_without_feeding_them():
    """step(t) flies on the relative / height predictions to t; only the IMU stream advances the filters."""
    w = PointMassWorld(seed=2, p=np.array([-2.0, 0.0, 4.0]))
    L = Lander(LanderConfig())
    w.fly(L, t_end=60.0, stop_on=(Phase.TRACKING, Phase.DESCENT))
    assert L.phase in (Phase.TRACKING, Phase.DESCENT) and L.rel.initialised and L._wind.n > 0
    t_filter = L.rel.t_s
    t = t_filter + 0.006  # a control instant between two IMU samples
    before = (L.rel.state, L.height.state, L._wind.wind_e.copy(), L._wind.n, L._hover.hover, L._last_imu)
    expect = L.rel.predict(t)
    L.step(t)
    after = (L.rel.state, L.height.state, L._wind.wind_e.copy(), L._wind.n, L._hover.hover, L._last_imu)
    assert L.rel.t_s == t_filter and L.height.state.t_s == before[1].t_s
    np.testing.assert_array_equal(after[0].p_rel_q0_m, before[0].p_rel_q0_m)
    np.testing.assert_array_equal(after[0].cov, before[0].cov)
    np.testing.assert_array_equal(after[2], before[2])
    assert after[3:] == before[3:]
    st = L.step_relative
    assert st.t_s == t
    np.testing.assert_array_equal(st.p_rel_q0_m, expect.p_rel_q0_m)
    np.testing.assert_array_equal(st.v_rel_q0_mps, expect.v_rel_q0_mps)
    assert L.status()["rel_x_m"] == float(expect.p_rel_q0_m[0])
