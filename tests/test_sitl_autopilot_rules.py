"""Sans-IO rules of the simulated autopilot (sitl.autopilot.Autopilot), flown on the real World."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from config.loader import ConfigError, load_config
from sitl.autopilot import Autopilot, AutopilotParams, Behaviour, MavResult, find_mode, mode_by_number
from sitl.autopilot.core import (
    LANDED_IN_AIR,
    LANDED_ON_GROUND,
    TM_ATTITUDE_IGNORE,
    TM_PITCH_RATE_IGNORE,
    TM_ROLL_RATE_IGNORE,
    TM_YAW_RATE_IGNORE,
)
from sitl.autopilot.params import default_params
from sitl.scenario import StartConfig, load_scenario
from sitl.world import World

RATES_IGNORED = TM_ROLL_RATE_IGNORE | TM_PITCH_RATE_IGNORE | TM_YAW_RATE_IGNORE


def calm_airborne(alt: float = 10.0):
    sc = load_scenario("hover")
    return sc.with_overrides(start=StartConfig(mode="airborne", p_e_m=(0.0, 0.0, alt), yaw_deg=90.0))


def make(flavour="px4", scenario=None, seed=3, params=None):
    w = World(scenario or calm_airborne(), seed)
    return w, Autopilot(w, flavour, params)


def level(yaw_deg=90.0, roll_deg=0.0, pitch_deg=0.0) -> Rotation:
    return Rotation.from_euler("ZYX", [math.radians(yaw_deg), math.radians(pitch_deg), math.radians(roll_deg)])


def stream(ap: Autopilot, seconds: float, R: Rotation, thrust: float, rate_hz: float = 20.0, **kw):
    n = int(round(seconds * rate_hz))
    for _ in range(n):
        ap.on_attitude_target(R, thrust, type_mask=kw.get("type_mask", RATES_IGNORED),
                              body_rates_q_radps=kw.get("rates"))
        ap.step(1.0 / rate_hz)


def tilt_deg(R: Rotation) -> float:
    return math.degrees(math.acos(max(-1.0, min(1.0, R.apply([0.0, 0.0, 1.0])[2]))))


# ---------------------------------------------------------------------------- modes and numbers
def test_px4_custom_mode_numbers_match_px4():
    expect = {"OFFBOARD": 393216, "POSCTL": 196608, "AUTO.LOITER": 50593792, "AUTO.LAND": 100925440,
              "AUTO.PRECLAND": 151257088, "AUTO.TAKEOFF": 33816576}
    for name, num in expect.items():
        assert find_mode("px4", name).number == num
        assert mode_by_number("px4", num).name == name


def test_ardupilot_copter_mode_numbers():
    expect = {"STABILIZE": 0, "GUIDED": 4, "LOITER": 5, "RTL": 6, "LAND": 9, "GUIDED_NOGPS": 20}
    for name, num in expect.items():
        assert find_mode("ardupilot", name).number == num
    assert find_mode("ardupilot", "offboard").name == "GUIDED_NOGPS"


@pytest.mark.parametrize("flavour,hold", [("px4", "AUTO.LOITER"), ("ardupilot", "LOITER")])
def test_airborne_start_is_armed_and_holding_position_and_altitude(flavour, hold):
    w, ap = make(flavour)
    ap.step(20.0)
    assert ap.armed and ap.mode.name == hold and ap.landed_state == LANDED_IN_AIR
    tr = w.truth()
    # holds on its own (biased) estimate: the estimate stays put, the truth within GPS/baro bias
    assert np.hypot(*(ap.nav.p_e_m[:2] - ap._hold_xy)) < 0.5
    assert abs(ap.nav.p_e_m[2] - ap._hold_z) < 0.3
    assert np.hypot(*tr.p_e_m[:2]) < 8.0 and abs(tr.p_e_m[2] - 10.0) < 3.0
    assert tilt_deg(tr.R_e_q) < 5.0


def test_unknown_and_unsupported_modes():
    _, ap = make("ardupilot")
    ap.step(0.5)
    assert ap.request_mode(99).result == MavResult.UNSUPPORTED
    assert ap.request_mode("STABILIZE").result == MavResult.DENIED  # needs RC: not simulated
    assert ap.mode.name == "LOITER"


# ---------------------------------------------------------------------------- PX4 offboard rules
def test_offboard_denied_without_stream_then_accepted_with_one():
    w, ap = make("px4")
    ap.step(1.0)
    assert ap.request_mode("OFFBOARD").result == MavResult.DENIED
    # a 1 Hz stream is too slow
    for _ in range(3):
        ap.on_attitude_target(level(), w.hover_thrust_norm)
        ap.step(1.0)
    assert not ap.setpoint_stream_ok()
    assert ap.request_mode("OFFBOARD").result == MavResult.DENIED
    stream(ap, 0.5, level(), w.hover_thrust_norm)
    assert ap.setpoint_stream_ok()
    assert ap.request_mode("OFFBOARD")
    assert ap.mode.name == "OFFBOARD"
    # a stream that pauses and resumes (MAVSDK offboard.stop() ... set_attitude(); start()) counts again
    assert ap.pilot_mode("loiter")
    ap.step(0.8)
    assert not ap.setpoint_stream_ok()
    ap.on_attitude_target(level(), w.hover_thrust_norm)
    assert ap.setpoint_stream_ok() and ap.request_mode("OFFBOARD")


@pytest.mark.parametrize("action,expect", [("hold", "AUTO.LOITER"), ("land", "AUTO.LAND")])
def test_setpoint_loss_triggers_configured_failsafe_after_com_of_loss_t(action, expect):
    base = default_params("px4")
    params = dataclasses.replace(base, offboard=dataclasses.replace(base.offboard, failsafe=action))
    w, ap = make("px4", params=params)
    stream(ap, 1.0, level(), w.hover_thrust_norm)
    assert ap.request_mode("offboard")
    t_last = ap.last_setpoint_t_s
    while ap.mode.name == "OFFBOARD" and ap.t_s < t_last + 3.0:
        ap.step(0.01)
    assert ap.mode.name == expect
    assert 1.0 <= ap.t_s - t_last <= 1.05  # COM_OF_LOSS_T = 1 s
    assert ap.counters.failsafes == 1
    assert any("Failsafe" in e.text for e in ap.drain_events())


def test_offboard_follows_thrust_and_tilt():
    w, ap = make("px4")
    ht = w.hover_thrust_norm
    stream(ap, 0.5, level(), ht)
    assert ap.request_mode("offboard")
    z0 = w.truth().p_e_m[2]
    stream(ap, 2.0, level(), min(1.0, ht + 0.15))
    assert w.truth().p_e_m[2] > z0 + 1.0  # climbs with thrust above hover
    # tilts as commanded (10 deg roll), on the estimate, so the true tilt is close
    stream(ap, 1.0, level(roll_deg=10.0), ht)
    assert tilt_deg(ap.nav.R_e_q) == pytest.approx(10.0, abs=1.5)
    assert tilt_deg(w.truth().R_e_q) == pytest.approx(10.0, abs=3.0)


def test_pilot_mode_change_takes_control_away():
    w, ap = make("px4")
    ht = w.hover_thrust_norm
    stream(ap, 0.5, level(), ht)
    assert ap.request_mode("offboard")
    assert ap.pilot_mode("loiter")
    assert ap.mode.name == "AUTO.LOITER" and ap.mode_source == "pilot"
    z0 = ap.nav.p_e_m[2]
    stream(ap, 2.0, level(), 1.0)  # full-thrust setpoints keep coming but no longer fly the vehicle
    assert abs(ap.nav.p_e_m[2] - z0) < 0.5
    assert ap.mode.name == "AUTO.LOITER"


def test_body_rate_setpoints_when_attitude_ignored():
    w, ap = make("px4")
    ht = w.hover_thrust_norm
    mask = TM_ATTITUDE_IGNORE
    stream(ap, 0.5, None, ht, type_mask=mask, rates=[0.0, 0.0, 0.0])
    assert ap.request_mode("offboard")
    stream(ap, 1.0, None, ht, type_mask=mask, rates=[0.0, 0.0, 0.5])  # 0.5 rad/s yaw left
    yaw0 = ap.nav.yaw_rad  # after the yaw loop's lag, the rate is the commanded one
    stream(ap, 1.0, None, ht, type_mask=mask, rates=[0.0, 0.0, 0.5])
    dyaw = math.remainder(ap.nav.yaw_rad - yaw0, 2 * math.pi)
    assert dyaw == pytest.approx(0.5, abs=0.1)
    assert tilt_deg(w.truth().R_e_q) < 3.0


def test_bad_setpoints_rejected_and_counted_never_crash():
    w, ap = make("px4")
    ht = w.hover_thrust_norm
    ok = level()
    assert not ap.on_attitude_target(ok, float("nan"))
    assert not ap.on_attitude_target(ok, 1.5)
    assert not ap.on_attitude_target(ok, -0.1)
    assert not ap.on_attitude_target(ok, ht, quat_norm=1.3)
    assert not ap.on_attitude_target(None, ht)
    assert not ap.on_attitude_target(None, ht, type_mask=TM_ATTITUDE_IGNORE | RATES_IGNORED)
    assert not ap.on_attitude_target(None, ht, type_mask=TM_ATTITUDE_IGNORE, body_rates_q_radps=[np.nan, 0, 0])
    c = ap.counters
    assert c.setpoints_rejected == 7 and c.setpoints_ok == 0
    assert c.by_reason["thrust_range"] == 2 and c.by_reason["quaternion_norm"] == 1
    assert not ap.setpoint_stream_ok()  # rejected setpoints do not make a stream
    ap.step(1.0)
    assert ap.mode.name == "AUTO.LOITER"


# ---------------------------------------------------------------------------- ground, takeoff, land
def _fake_world(**kw):
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parent))
    from sitl_fake_world import FakeWorld

    return FakeWorld(**kw)


@pytest.mark.parametrize("flavour", ["px4", "ardupilot"])
def test_arm_takeoff_hold_land_disarm(flavour):
    w, ap = make(flavour, scenario=load_scenario("hover"))
    ap.step(1.0)
    assert not ap.armed and ap.landed_state == LANDED_ON_GROUND
    assert ap.takeoff(5.0).result == MavResult.DENIED  # disarmed
    if flavour == "ardupilot":
        assert ap.request_mode("GUIDED")
    assert ap.arm()
    assert ap.takeoff(5.0)
    ap.step(8.0)
    assert not ap.landed
    assert ap.nav.p_e_m[2] == pytest.approx(ap.home_e_m[2] + 5.0, abs=0.5)
    if flavour == "px4":
        assert ap.mode.name == "AUTO.LOITER"  # PX4 switches to hold after takeoff
    assert ap.disarm().result == MavResult.DENIED  # in the air
    assert ap.request_mode("land")
    for _ in range(300):
        ap.step(0.1)
        if not ap.armed:
            break
    assert not ap.armed and ap.landed
    assert w.truth().on_ground


@pytest.mark.parametrize("flavour", ["px4", "ardupilot"])
def test_land_from_hold_touches_down_gently_and_disarms(flavour):
    w, ap = make(flavour, scenario=calm_airborne(alt=4.0))
    ap.step(1.0)
    assert ap.request_mode("land")
    for _ in range(200):
        ap.step(0.1)
        if not ap.armed:
            break
    assert not ap.armed and ap.landed and ap.landed_state == LANDED_ON_GROUND
    assert w.truth().on_ground
    assert w.touchdown is not None and abs(w.touchdown.vz_mps) < 1.0 and w.touchdown.tilt_deg < 5.0


def test_preflight_auto_disarm_when_never_taking_off():
    _, ap = make("px4", scenario=load_scenario("hover"))
    ap.step(1.0)
    assert ap.arm()
    ap.step(9.0)
    assert ap.armed
    ap.step(1.5)
    assert not ap.armed


def test_force_disarm_in_air():
    w, ap = make("px4")
    ap.step(1.0)
    assert ap.disarm(force=True)
    ap.step(0.5)
    assert w.truth().v_e_mps[2] < -3.0  # falls


# ---------------------------------------------------------------------------- ArduPilot GUIDED
def test_ardupilot_thrust_is_climb_rate_by_default():
    w, ap = make("ardupilot")
    ap.step(1.0)
    assert ap.request_mode("GUIDED_NOGPS")
    z0 = w.truth().p_e_m[2]
    stream(ap, 4.0, level(), 0.5)  # 0.5 = hold altitude
    assert abs(w.truth().p_e_m[2] - z0) < 0.5
    stream(ap, 1.0, level(), 1.0)  # settle into the climb
    z1 = ap.nav.p_e_m[2]
    stream(ap, 2.0, level(), 1.0)  # 1.0 = WPNAV_SPEED_UP = 2.5 m/s
    assert (ap.nav.p_e_m[2] - z1) / 2.0 == pytest.approx(2.5, abs=0.4)


def test_ardupilot_guid_options_bit3_makes_it_thrust():
    base = default_params("ardupilot")
    params = dataclasses.replace(base, guided=dataclasses.replace(base.guided, options=8))
    w, ap = make("ardupilot", params=params)
    ap.step(1.0)
    assert ap.request_mode("GUIDED_NOGPS")
    stream(ap, 1.5, level(), 0.5 * w.hover_thrust_norm)  # half hover thrust: it sinks fast
    assert w.truth().v_e_mps[2] < -2.0


def test_ardupilot_guid_timeout_levels_and_holds_climb_rate():
    w, ap = make("ardupilot")
    ap.step(1.0)
    assert ap.request_mode("GUIDED")
    stream(ap, 1.0, level(pitch_deg=8.0), 0.5)
    assert tilt_deg(ap.nav.R_e_q) > 6.0
    ap.step(2.5)
    assert tilt_deg(ap.nav.R_e_q) > 6.0  # still obeying within GUID_TIMEOUT (3 s)
    ap.step(1.5)
    assert tilt_deg(ap.nav.R_e_q) < 2.0  # timed out: level
    assert abs(ap.nav.v_e_mps[2]) < 0.3  # climb rate 0
    assert ap.mode.name == "GUIDED"


def test_ardupilot_guid_timeout_with_thrust_as_thrust_holds_climb_rate_not_the_last_thrust():
    """Copter's angle_control_run drops use_thrust at GUID_TIMEOUT and holds climb rate 0: a dead
    companion's last thrust (below hover while it started a descent) is not held any longer."""
    base = default_params("ardupilot")
    params = dataclasses.replace(base, guided=dataclasses.replace(base.guided, options=8, timeout_s=1.0))
    w, ap = make("ardupilot", params=params)
    ap.step(1.0)
    assert ap.request_mode("GUIDED_NOGPS")
    stream(ap, 0.5, level(), 0.9 * w.hover_thrust_norm)  # a descent being started, then silence
    ap.step(0.9)
    assert w.truth().v_e_mps[2] < -0.6  # within GUID_TIMEOUT the last thrust still flies
    ap.step(2.5)
    assert abs(w.truth().v_e_mps[2]) < 0.3  # timed out: climb rate 0, not a fall
    assert ap.mode.name == "GUIDED_NOGPS"


# ---------------------------------------------------------------------------- estimator
def test_estimate_carries_gps_and_mag_bias_not_truth():
    w = _fake_world(airborne=True, mag_bias_rad=0.08, gps_bias_m=(3.0, -2.0, 0.0), baro_bias_m=0.7)
    ap = Autopilot(w, "px4")
    ap.step(15.0)
    n = ap.nav
    np.testing.assert_allclose(n.p_e_m[:2] - w.p[:2], [3.0, -2.0], atol=0.4)
    assert n.p_e_m[2] - w.p[2] == pytest.approx(0.7, abs=0.2)
    dyaw = math.remainder(n.yaw_rad - w.R.as_euler("ZYX")[0], 2 * math.pi)
    assert dyaw == pytest.approx(0.08, abs=0.02)
    # roll / pitch are the filter's own, close to truth in a steady hover
    assert tilt_deg(n.R_e_q * w.R.inv()) < 3.0 + math.degrees(0.08)


def test_params_files_load_and_bad_key_is_a_config_error(tmp_path):
    assert default_params("px4").offboard.loss_timeout_s == 1.0
    assert default_params("ardupilot").guided.timeout_s == 3.0
    bad = tmp_path / "bad.yaml"
    bad.write_text("flavour: px4\noffboard: {loss_timeout: 2}\n")
    with pytest.raises(ConfigError, match="offboard.loss_timeout"):
        load_config(bad, AutopilotParams)


def test_step_is_deterministic_for_a_seed():
    def run():
        w, ap = make("px4", scenario=load_scenario("thesis"), seed=11)
        ap.step(3.0)
        return w.truth().p_e_m, ap.nav.p_e_m

    a, b = run(), run()
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])


def test_gps_glitch_is_gated_then_reset_like_ekf2():
    from sitl.scenario import GpsGlitch

    sc = calm_airborne().with_overrides(gps_glitch=GpsGlitch(t_s=5.0, offset_e_m=(20.0, 0.0, 0.0), duration_s=None))
    w, ap = make("px4", scenario=sc)
    ap.step(5.0)
    x0 = ap.nav.p_e_m[0]
    ap.step(3.0)  # glitch rejected: the estimate (and so the vehicle) stays put
    assert abs(ap.nav.p_e_m[0] - x0) < 1.0 and abs(w.truth().p_e_m[0]) < 2.0
    assert ap.nav_est.gps_rejected > 10 and ap.nav_est.gps_resets == 0
    ap.step(3.0)  # after gps_reset_s (5 s) it resets to GPS: the estimate jumps 20 m
    assert ap.nav_est.gps_resets == 1
    assert ap.nav.p_e_m[0] - x0 == pytest.approx(20.0, abs=2.0)


def test_no_failsafe_while_disarmed_in_offboard():
    w, ap = make("px4", scenario=load_scenario("hover"))
    ap.step(1.0)
    stream(ap, 0.5, level(), 0.0)
    assert ap.request_mode("offboard")
    ap.step(3.0)
    assert ap.mode.name == "OFFBOARD" and ap.counters.failsafes == 0


@pytest.mark.parametrize("flavour", ["px4", "ardupilot"])
def test_rtl_flies_home_at_altitude_then_lands(flavour):
    w, ap = make(flavour, scenario=calm_airborne(alt=5.0))
    ap.step(1.0)
    ap.home_e_m = ap.nav.p_e_m + np.array([8.0, -4.0, -ap.nav.p_e_m[2]])  # home 9 m away, on the ground
    assert ap.request_mode("rtl")
    for _ in range(600):
        ap.step(0.1)
        if ap.landed:
            break
    assert ap.landed
    assert np.hypot(*(ap.nav.p_e_m[:2] - ap.home_e_m[:2])) < 2.0  # at home on its own (GPS-noisy) estimate
    assert w.touchdown is not None and abs(w.touchdown.vz_mps) < 1.0
    ap.step(3.0)
    assert not ap.armed


def test_tilt_estimate_stays_true_while_accelerating_gps_aided():
    """A multirotor's accelerometer feels thrust along body z, so an accelerometer-only filter
    would call a sustained 10 deg bank 'level'; the GPS-velocity reference keeps it true."""
    w, ap = make("px4")
    ht = w.hover_thrust_norm
    stream(ap, 0.5, level(), ht)
    assert ap.request_mode("offboard")
    worst = 0.0
    for _ in range(6):
        stream(ap, 1.0, level(roll_deg=10.0), ht / math.cos(math.radians(10.0)))
        worst = max(worst, abs(tilt_deg(w.truth().R_e_q) - tilt_deg(ap.nav.R_e_q)))
    assert worst < 1.5
    stream(ap, 3.0, level(), ht)
    assert tilt_deg(w.truth().R_e_q) < 1.5  # "level" on the estimate is level for real


@pytest.mark.parametrize("flavour", ["px4", "ardupilot"])
def test_takeoff_holds_the_altitude_asked_for_not_where_reached_fired(flavour):
    """Issue 14 (12): `--hover` held 2.63-2.73 m for 3 m (the hold took the height at "reached")."""
    w, ap = make(flavour, scenario=load_scenario("hover"))
    ap.step(1.0)
    if flavour == "ardupilot":
        assert ap.request_mode("GUIDED")
    assert ap.arm() and ap.takeoff(3.0)
    ap.step(12.0)
    z0 = float(ap.home_e_m[2])
    heights = []  # the autopilot's own height estimate, which its hold regulates (truth adds the baro / GPS drift)
    for _ in range(80):  # 8 s of hold
        ap.step(0.1)
        heights.append(float(ap.nav.p_e_m[2]) - z0)
    assert abs(float(np.mean(heights)) - 3.0) < 0.08 and min(heights) > 2.85, (min(heights), float(np.mean(heights)))


@pytest.mark.parametrize("flavour,offboard,action,expect", [
    ("px4", "offboard", "rtl", "AUTO.RTL"), ("px4", "offboard", "land", "AUTO.LAND"),
    ("ardupilot", "guided_nogps", "rtl", "RTL"), ("ardupilot", "guided_nogps", "land", "LAND")])
def test_rc_loss_failsafe_takes_over_from_offboard(flavour, offboard, action, expect):
    """The fault matrix's RC-loss case (sitl console ``rc_loss``): the failsafe mode wins over the
    companion's setpoints, which keep coming but no longer fly the vehicle."""
    w, ap = make(flavour)
    ht = w.hover_thrust_norm
    stream(ap, 0.5, level(), ht if flavour == "px4" else 0.5)
    assert ap.request_mode(offboard)
    ack = ap.rc_failsafe(action)
    assert ack and ap.mode.name == expect and ap.mode_source == "failsafe"
    assert ap.counters.failsafes == 1
    assert any(f"Failsafe: RC lost, {expect}" in e.text for e in ap.drain_events())
    stream(ap, 1.0, level(roll_deg=20.0), 1.0)
    assert ap.mode.name == expect and tilt_deg(ap.nav.R_e_q) < 10.0
    assert not ap.rc_failsafe("nonsense")


def test_rc_loss_on_the_ground_does_nothing():
    sc = load_scenario("hover")
    w, ap = make("px4", scenario=sc)
    ap.step(1.0)
    assert not ap.rc_failsafe("rtl") and ap.mode.name == "AUTO.LOITER"
