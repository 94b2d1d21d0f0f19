"""Fail fast when the target or the wind is beyond the airframe (guidance/feasibility.py)."""

import dataclasses

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from estimation.measurements import AttitudeSample, ImuSample, Phase, TargetGpsSample, VehicleNavSample
from guidance.envelope import envelope_of
from guidance.feasibility import FeasibilityMonitor
from guidance.lander import Lander
from guidance.params import FeasibilityParams, LanderConfig, VehicleModel

ENV30 = envelope_of(VehicleModel())  # 10.23 m/s at 30 deg


def _run(mon, t0, t1, v_s, wind=None, dt=0.02):
    """Feed a constant target velocity / wind from t0 to t1; the first abort reason and its time."""
    t = t0
    while t < t1 - 1e-9:
        why = mon.update(t, np.asarray(v_s, float), None if wind is None else np.asarray(wind, float))
        if why:
            return t, why
        t += dt
    return None, ""


def test_a_target_faster_than_the_airframe_aborts_after_hold_s_with_the_numbers():
    mon = FeasibilityMonitor(FeasibilityParams(), ENV30)
    t, why = _run(mon, 0.0, 20.0, [10.3, 0.0])
    assert t == pytest.approx(5.0, abs=0.03)  # hold_s: infeasible from the first sample on
    assert why.startswith("target at 10.3 m/s is faster than this airframe's 10.2 m/s at the 30 deg tilt limit "
                          "(vehicle.max_tilt_deg)"), why


def test_a_target_the_airframe_can_ride_with_never_aborts():
    mon = FeasibilityMonitor(FeasibilityParams(), ENV30)
    assert _run(mon, 0.0, 60.0, [10.0, 0.0], wind=[1.0, -1.0]) == (None, "")  # needs 9.06 m/s of 10.23
    assert mon.required_mps == pytest.approx(9.055, abs=1e-3)


def test_a_gps_velocity_spike_does_not_abort():
    """2 s at 20 m/s (a glitch the CV filter did not gate) in a 5 m/s track: filtered, and too short."""
    mon = FeasibilityMonitor(FeasibilityParams(), ENV30)
    assert _run(mon, 0.0, 10.0, [5.0, 0.0]) == (None, "")
    assert _run(mon, 10.0, 12.0, [20.0, 0.0]) == (None, "")
    assert mon.required_mps > ENV30.max_airspeed_mps  # it did cross the limit for a while
    assert _run(mon, 12.0, 40.0, [5.0, 0.0]) == (None, "")
    # ...while the same speed held on aborts
    t, why = _run(mon, 40.0, 60.0, [20.0, 0.0])
    assert t is not None and 40.0 + 5.0 <= t < 40.0 + 6.0 and "target at" in why


def test_a_gust_does_not_abort_but_a_mean_wind_beyond_the_tilt_limit_does():
    mon = FeasibilityMonitor(FeasibilityParams(), ENV30)
    assert _run(mon, 0.0, 30.0, [0.0, 1.0], wind=[8.0, 0.0]) == (None, "")
    assert _run(mon, 30.0, 36.0, [0.0, 1.0], wind=[15.0, 0.0]) == (None, "")  # a 6 s gust: wind_tau_s 15 s
    t, why = _run(mon, 36.0, 120.0, [0.0, 1.0], wind=[15.0, 0.0])
    assert t is not None and t > 40.0
    assert why.startswith("wind ") and "over a target moving at 1.0 m/s" in why
    assert why.endswith("beyond this airframe's 10.2 m/s at the 30 deg tilt limit (vehicle.max_tilt_deg)"), why


def test_disabled_missing_velocity_and_fraction():
    off = FeasibilityMonitor(FeasibilityParams(enabled=False), ENV30)
    assert _run(off, 0.0, 20.0, [30.0, 0.0]) == (None, "")
    mon = FeasibilityMonitor(FeasibilityParams(), ENV30)
    mon.update(0.0, np.array([30.0, 0.0]), None)
    assert mon.update(4.0, None, None) == "" and mon.since_s is None  # no velocity: the timer restarts
    half = FeasibilityMonitor(FeasibilityParams(airspeed_fraction=0.5), ENV30)
    t, why = _run(half, 0.0, 20.0, [6.0, 0.0])
    assert t is not None and "5.1 m/s" in why and "feasibility.airspeed_fraction" in why


def _lander_with_target(v_target, t_end, cfg=None, glitch=None):
    """A hovering vehicle fed at 50 Hz and a target GPS at 5 Hz; returns the lander."""
    L = Lander(cfg or LanderConfig())
    p_s = np.array([80.0, 0.0, 0.0])
    t, k = 0.0, 0
    started = False
    while t <= t_end:
        L.on_attitude(AttitudeSample(t, Rotation.identity(), np.zeros(3)))
        L.on_imu(ImuSample(t, np.array([0.0, 0.0, 9.80665]), np.zeros(3)))
        L.on_nav(VehicleNavSample(t, np.array([0.0, 0.0, 10.0]), np.zeros(3)))
        if k % 10 == 0:
            p = p_s + np.array([v_target, 0.0, 0.0]) * t
            v = np.array([v_target, 0.0, 0.0])
            if glitch is not None and glitch[0] <= t < glitch[1]:
                p, v = p + np.array([0.0, 20.0, 0.0]), v + np.array([0.0, 15.0, 0.0])
            L.on_target_gps(TargetGpsSample(t, p, v))
        if not started and t >= 0.2:
            started, _ = L.start(t)
        if started:
            L.step(t)
        t, k = t + 0.02, k + 1
    return L


def test_the_lander_aborts_early_for_a_too_fast_target_and_says_why():
    L = _lander_with_target(12.0, 8.0)
    trs = [tr for tr in L.transitions if tr[2] == Phase.ABORT]
    assert len(trs) == 1 and 5.0 < trs[0][0] < 7.0
    assert "target at 12.0 m/s is faster than this airframe's 10.2 m/s at the 30 deg tilt limit" in trs[0][3]


def test_the_lander_flies_a_faster_v_m_for_a_fast_target_it_can_catch():
    L = _lander_with_target(8.0, 8.0)
    assert L.phase == Phase.RENDEZVOUS
    assert L.status()["v_m_mps"] == pytest.approx(9.2, abs=0.01)  # min(8 + 2, 0.9 * 10.23)
    slow = _lander_with_target(3.0, 3.0)
    assert slow.status()["v_m_mps"] == pytest.approx(6.0)
    fixed = _lander_with_target(8.0, 3.0, cfg=dataclasses.replace(
        LanderConfig(), rendezvous=dataclasses.replace(LanderConfig().rendezvous, adapt_speed=False)))
    assert fixed.status()["v_m_mps"] == pytest.approx(6.0)


def test_a_gps_glitch_does_not_abort_the_lander():
    """A 20 m / 15 m/s jump for 2 s of target GPS on a 5 m/s target: no abort."""
    L = _lander_with_target(5.0, 20.0, glitch=(8.0, 10.0))
    assert L.phase == Phase.RENDEZVOUS and not any(tr[2] == Phase.ABORT for tr in L.transitions)


def test_lockstep_a_15_mps_target_is_aborted_early_with_the_reason():
    """campaign_speed_15 in lockstep: ABORT within seconds (not a 150 s timeout), naming the key."""
    from harness.fly import fly
    from guidance.params import load_lander_config

    dbg: dict = {}
    res = fly("campaign_speed_15", 1, lander_cfg=load_lander_config("lander_tuned"), max_sim_s=25.0, _debug=dbg)
    aborts = [tr for tr in dbg["lander"].transitions if tr[2] == Phase.ABORT]
    assert len(aborts) == 1, dbg["lander"].transitions
    t_abort, _, _, why = aborts[0]
    assert t_abort < 12.0
    assert "faster than this airframe's 13.1 m/s at the 40 deg tilt limit (vehicle.max_tilt_deg)" in why, why
    assert res.outcome == "aborted" and why in res.reason, res.reason


def test_a_gust_at_the_start_does_not_stand_for_the_mean_wind():
    mon = FeasibilityMonitor(FeasibilityParams(), ENV30)
    assert _run(mon, 0.0, 4.0, [0.0, 1.0], wind=[15.0, 0.0]) == (None, "")  # the first seconds: a gust
    assert _run(mon, 4.0, 60.0, [0.0, 1.0], wind=[8.0, 0.0]) == (None, "")
    assert mon.wind_mps == pytest.approx(8.0, abs=0.3)


def test_before_wind_tau_s_the_target_alone_is_judged_and_quoted():
    """A headwind cannot condemn a target before wind_tau_s; the message quotes what was judged."""
    head = FeasibilityMonitor(FeasibilityParams(), ENV30)
    t, why = _run(head, 0.0, 20.0, [12.0, 0.0], wind=[-3.0, 0.0])  # 15 m/s of air, judged 12 at first
    assert t == pytest.approx(5.0, abs=0.03)
    assert "needs 12.0 m/s of airspeed" in why and "wind" not in why, why
    ok = FeasibilityMonitor(FeasibilityParams(), ENV30)
    assert _run(ok, 0.0, 14.0, [9.0, 0.0], wind=[-3.0, 0.0]) == (None, "")  # 12 m/s of air, not yet judged
    t, why = _run(ok, 14.0, 40.0, [9.0, 0.0], wind=[-3.0, 0.0])
    assert t is not None and 20.0 <= t < 21.0 and why.startswith("target at 9.0 m/s") and "in 3.0 m/s of wind" in why
