"""The core outside its tuning (issue 11): camera time offset, manoeuvring target, the contact gate.

Short lockstep landings with the synthetic camera (its stamp-error model de-rotates with the true
attitude at the wrong instant, as the real chain does with the estimated one: harness/camera.py).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from guidance.params import TrackingParams, load_lander_config
from guidance.tracking import DescentRamp
from harness.fly import fly
from sitl.scenario import load_scenario

# Lockstep flights: a few tens of simulated seconds each, but the shared 2-core machine runs them
# ~10x slower than an idle one; the per-test limit is for that, not for hiding a hang.
pytestmark = pytest.mark.timeout(1500)

TUNED = load_lander_config("lander_tuned")
LEGACY = load_lander_config("lander_tuned_legacy")


def _hover_over_braking_target():
    """Airborne 4 m over a pad at rest that pulls away at 2 m/s^2 to 3 m/s (t = 3 s), rides 3 s and
    brakes at 2 m/s^2 to a stand: both manoeuvres while the vehicle tracks and descends."""
    return load_scenario("stationary").with_settings({
        "name": "brake_2mps2", "start.p_e_m": [0.0, 0.0, 4.0],
        "target.motion": "accel_brake", "target.p0_e_m": [0.0, 0.0, 0.0], "target.heading_deg": 90.0,
        "target.speed_mps": 0.0, "target.speed2_mps": 3.0, "target.accel_mps2": 2.0,
        "target.hold_s": 3.0, "target.manoeuvre_t_s": 3.0,
    })


def _recorded_flight(sc, max_sim_s: float):
    """fly() with every Lander.step's (t, phase before, phase after, contact_err_m, height_m, frozen)."""
    dbg: dict = {}
    steps: list[tuple[float, str, str, float, float, float]] = []
    from guidance.lander import Lander

    orig = Lander.step

    def step(self, t_s):
        before = self.phase.value
        sp = orig(self, t_s)
        st = self.status()
        steps.append((t_s, before, self.phase.value, st.get("contact_err_m", float("nan")), st.get("height_m", float("nan")),
                      st.get("descent_frozen", 0.0)))
        return sp

    Lander.step = step
    try:
        res = fly(sc, 1, vision="synthetic", lander_cfg=TUNED, max_sim_s=max_sim_s, _debug=dbg)
    finally:
        Lander.step = orig
    return res, dbg["recorder"].rows, steps


@pytest.fixture(scope="module")
def stamp_flight():
    """A short landing on a stationary pad with every capture stamp 40 ms early (+-5 ms)."""
    sc = load_scenario("stationary").with_settings({"camera_stamp_offset_s": -0.04, "camera_stamp_jitter_s": 0.005})
    return _recorded_flight(sc, 30.0)


def test_time_offset_converges_to_a_known_offset_in_a_landing_and_its_sigma_covers_the_error(stamp_flight) -> None:
    res, _, _ = stamp_flight
    true_tau = 0.04  # stamps 40 ms early: capture = stamp + 40 ms
    err = abs(res.time_offset_s - true_tau)
    assert res.time_offset_sigma_s < 0.005  # learnt: the prior was 50 ms
    assert err <= 3.0 * res.time_offset_sigma_s, (res.time_offset_s, res.time_offset_sigma_s)
    assert err < 0.006
    assert res.rel_longest_rejection_s < 0.5  # the gate never locked vision out


def test_legacy_switch_takes_stamps_as_capture_times() -> None:
    assert not LEGACY.relative.estimate_time_offset and LEGACY.relative.target_model == "cv"
    assert LEGACY.tracking.descent_gate == "error" and LEGACY.tracking.accel_feedforward == 0.0


def test_lander_tuned_legacy_differs_from_lander_tuned_only_in_the_issue11_switches() -> None:
    from config.loader import to_dict

    a, b = to_dict(TUNED), to_dict(LEGACY)
    diffs = []

    def walk(x, y, pre=""):
        for k in x:
            if isinstance(x[k], dict):
                walk(x[k], y[k], f"{pre}{k}.")
            elif x[k] != y[k]:
                diffs.append(pre + k)

    walk(a, b)
    switches = {"tracking.accel_feedforward", "tracking.descent_gate", "tracking.contact_error_m",
                "relative.target_model", "relative.estimate_time_offset", "relative.time_offset_sigma_s",
                "tracking.go_around_error_m", "tracking.touchdown_confirm",  # the last metre (test_last_metre.py)
                "tracking.descent_fix_max_age_s", "tracking.deck_edge_m", "tracking.impact_dv_mps"}
    assert set(diffs) <= switches, set(diffs) - switches


def _lag_s(rows, t0: float, t1: float) -> float:
    """Lag of the estimated relative velocity behind the truth over [t0, t1] (cross-correlation peak)."""
    t = np.array([r[0] for r in rows])
    m = (t >= t0) & (t <= t1) & np.array([np.isfinite(r[9][:2]).all() for r in rows])
    ts = t[m]
    ev = np.array([r[9][:2] for r in rows])[m]
    tv_all = np.array([r[7][:2] for r in rows])
    best, best_c = float("nan"), -np.inf
    ev0 = ev - ev.mean(axis=0)
    for lag in np.arange(-0.2, 0.5 + 1e-9, 0.005):
        tv = np.stack([np.interp(ts - lag, t, tv_all[:, i]) for i in range(2)], axis=1)
        tv0 = tv - tv.mean(axis=0)
        c = float(np.sum(ev0 * tv0)) / math.sqrt(float(np.sum(ev0 * ev0)) * float(np.sum(tv0 * tv0)))
        if c > best_c:
            best, best_c = float(lag), c
    return best


def test_target_braking_at_2_mps2_is_tracked_with_relative_velocity_lag_under_50_ms() -> None:
    # Only the tracking is scored: this landing, descending while the target pulls away and brakes
    # at 2 m/s^2, loses the pad low and does not land (a failure issue 11 leaves open).
    res, rows, _ = _recorded_flight(_hover_over_braking_target(), 13.0)
    # pull-away 3.0-4.5 s, ride 4.5-7.5 s, brake 7.5-9.0 s (scenario time): both 2 m/s^2 manoeuvres,
    # scored while the pad is tracked (up to a loss, if any: a blind stretch is prediction, not tracking)
    t_lost = next((p[0] for p in res.phases if p[2] == "ACQUISITION"), 12.0)
    assert t_lost > 9.2, res.phases  # both manoeuvres are inside the window
    lag = _lag_s(rows, 2.5, min(12.0, t_lost))
    assert abs(lag) <= 0.05, lag


def test_descent_never_commits_while_the_predicted_error_at_contact_exceeds_its_threshold(stamp_flight) -> None:
    res, rows, steps = stamp_flight
    thr = TUNED.tracking.contact_error_m
    low = TUNED.tracking.low_height_m
    went_blind = [s for s in steps if s[1] == "DESCENT" and s[2] == "FINAL"]
    assert went_blind, "never went blind"
    for t, _, _, e_c, h, _ in went_blind:
        assert e_c < thr, (t, e_c)
    descending_low = [s for s in steps if s[1] == "DESCENT" and s[2] == "DESCENT" and s[4] < low and s[5] == 0.0]
    assert descending_low
    assert all(s[3] < thr for s in descending_low), max(s[3] for s in descending_low)


def test_contact_gate_is_never_relaxed_by_waiting_but_the_legacy_gate_is() -> None:
    base = TrackingParams(descent_error_m=0.5, descent_error_low_m=0.08, low_height_m=1.5, descent_patience_s=10.0)
    legacy = DescentRamp(base, 1.2)
    contact = DescentRamp(dataclasses.replace(base, descent_gate="contact", contact_error_m=0.08), 1.2)
    for _ in range(3000):  # 60 s at 50 Hz with a 9 cm error at 1.2 m
        legacy.update(0.02, 0.09, height_m=1.2)
        contact.update(0.02, 0.09, height_m=1.2)
    assert contact.frozen and contact.z_cmd_m == 1.2
    assert legacy.z_cmd_m < 0.0  # patience relaxed it and it kept descending: the behaviour issue 11 removes


def test_campaign_grid_flies_every_issue11_row_before_and_after() -> None:
    from harness.campaign import ISSUE11_ROWS, LEGACY_LANDER, campaign_scenarios, expand, resolve_scenarios

    grid = resolve_scenarios("all")
    assert grid == campaign_scenarios()
    for n in ISSUE11_ROWS:
        assert n in grid and f"{n}@{LEGACY_LANDER}" in grid
    before, after = expand([f"weave_hard@{LEGACY_LANDER}", "weave_hard"], [3])
    assert (before.scenario_file, before.lander_config) == ("weave_hard", LEGACY_LANDER)
    assert (after.scenario_file, after.lander_config) == ("weave_hard", "lander_tuned")
    assert before.key != after.key
    with pytest.raises(ValueError):
        resolve_scenarios("weave_hard@no_such_lander")
