"""The autopilots' own precision landing in sitl (sitl/autopilot/precland.py), as their firmware does it."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from companion import landing_target as lt
from companion.frames import enu_to_ned
from companion.mavlink_codec import MavCodec, mavlink
from sitl.autopilot import Autopilot, Behaviour
from sitl.autopilot.params import default_params
from sitl.autopilot.precland import AP_EKF_INIT_S, PLD_STATE_TIMEOUT_S, ApPrecLand, Px4Lte
from sitl.autopilot.precland_params import PlndParams, Px4PrecLandParams
from sitl.mavlink_face import MavlinkFace
from sitl.scenario import StartConfig, load_scenario
from sitl.world import World


def _world(alt: float = 8.0, scenario: str = "hover", seed: int = 2) -> World:
    sc = load_scenario(scenario).with_overrides(start=StartConfig(mode="airborne", p_e_m=(0.0, 0.0, alt), yaw_deg=90.0))
    return World(sc, seed)


def _truth_target(ap: Autopilot, pad_e: np.ndarray, flavour: str) -> lt.LandingTarget | None:
    """A perfect sensor: the pad relative to the vehicle's true position, in the estimate's Q0 / body."""
    w = ap.world
    tr = w.truth()
    R = ap.nav.R_e_q
    yaw = math.atan2(R.as_matrix()[1, 0], R.as_matrix()[0, 0])
    rel_e = pad_e - tr.p_e_m
    p_q0 = Rotation.from_euler("z", -yaw).apply(rel_e)
    t_us = int(ap.t_s * 1e6)
    if flavour == "px4":
        return lt.px4_local_ned(p_q0, R, enu_to_ned(ap.nav.p_e_m), t_us)
    return lt.ardupilot_body_frd(p_q0, R, t_us)


def _fly(ap: Autopilot, seconds: float, pad_e: np.ndarray | None, flavour: str, cam_hz: float = 20.0) -> None:
    n = int(round(seconds * cam_hz))
    for _ in range(n):
        ap.step(1.0 / cam_hz)
        if pad_e is not None and not ap.landed:
            m = _truth_target(ap, pad_e, flavour)
            if m is not None:
                ap.on_landing_target(m, ap.t_s, ap.t_s)


# ------------------------------------------------------------------------------------------- PX4
def test_px4_precland_lands_on_the_target_through_its_states() -> None:
    w = _world(6.0)
    ap = Autopilot(w, "px4")
    ap.step(0.5)
    pad = np.array([1.0, -0.8, 0.0])
    _fly(ap, 1.0, pad, "px4")
    assert ap.request_mode("precland")
    assert ap.mode.name == "AUTO.PRECLAND" and ap.behaviour == Behaviour.PRECLAND
    _fly(ap, 40.0, pad, "px4")
    states = [s for _, s in ap.precland_sim().px4.transitions]
    assert states[:3] == ["Start", "HorizontalApproach", "DescendAboveTarget"], states
    assert ap.landed
    tr = w.truth()
    assert math.hypot(tr.p_e_m[0] - pad[0], tr.p_e_m[1] - pad[1]) < 0.3


def test_px4_precland_without_a_target_searches_then_falls_back() -> None:
    w = _world(5.0)
    ap = Autopilot(w, "px4")
    ap.step(0.5)
    assert ap.request_mode("precland")
    _fly(ap, 8.0, None, "px4")
    pl = ap.precland_sim().px4
    assert pl.state == "Search"
    assert ap.nav.p_e_m[2] > 8.0  # climbing to PLD_SRCH_ALT = 10 m above home
    _fly(ap, Px4PrecLandParams().pld_srch_tout + 1.0, None, "px4")
    assert pl.state == "Fallback"
    z0 = ap.nav.p_e_m[2]
    _fly(ap, 3.0, None, "px4")
    assert ap.nav.p_e_m[2] < z0 - 1.0  # normal landing: straight down


def test_px4_precland_horizontal_approach_times_out_on_a_target_it_cannot_reach() -> None:
    """A target always 1 m ahead of the vehicle (a pad moving with it): never within PLD_HACC_RAD ->
    STATE_TIMEOUT (10 s) -> Fallback, as precland.cpp does."""
    w = _world(6.0)
    ap = Autopilot(w, "px4")
    ap.step(0.5)
    ap.request_mode("precland")
    for _ in range(int((PLD_STATE_TIMEOUT_S + 3.0) * 20)):
        ap.step(0.05)
        pad = w.truth().p_e_m + np.array([1.0, 0.0, -w.truth().p_e_m[2]])
        ap.on_landing_target(_truth_target(ap, pad, "px4"), ap.t_s, ap.t_s)
    assert [s for _, s in ap.precland_sim().px4.transitions][-1] == "Fallback"


def test_px4_refuses_position_in_a_body_frame() -> None:
    w = _world(5.0)
    ap = Autopilot(w, "px4")
    ap.step(0.2)
    m = lt.ardupilot_body_frd(np.array([0.0, 0.0, -5.0]), ap.nav.R_e_q, 0)
    ap.on_landing_target(m, ap.t_s, None)
    assert ap.precland_sim().refused == 1 and ap.precland_sim().pose() is None
    assert any("coordinate frame 12 unsupported" in e.text for e in ap.drain_events())


def test_px4_lte_on_angles_scales_the_ray_with_the_rangefinder() -> None:
    """landing_target_estimator: angles + dist_bottom -> x_abs / y_abs; published from the 2nd report."""
    p = Px4PrecLandParams()
    lte = Px4Lte()
    q = (math.cos(math.radians(45.0)), 0.0, 0.0, math.sin(math.radians(45.0)))  # level, yaw 90 (north)
    R = Rotation.from_quat([q[1], q[2], q[3], q[0]])
    pos, vel = [10.0, 20.0, 5.0], [0.0, 0.0, 0.0]
    rel_e = np.array([0.4, -0.6, -5.0])  # pad 0.4 m east, 0.6 m south, 5 m below
    for k in range(5):
        m = lt.px4_irlock_angles(Rotation.from_euler("z", -90, degrees=True).apply(rel_e), R, 0, sens_rot=p.ltest_sens_rot)
        lte.predict(0.05 * k, (0.0, 0.0, 0.0), p)
        lte.on_irlock(0.05 * k, m.angle_x_rad, m.angle_y_rad, q, pos, vel, 5.0, p)
        if k == 0:
            assert lte.pose is None  # LTE initialises on the first report, publishes on the next
    np.testing.assert_allclose(lte.pose.p_e_m, [10.4, 19.4, 0.0], atol=1e-6)
    # no dist_bottom (beyond the rangefinder): LTE cannot use the report
    n = lte.published
    lte.on_irlock(0.3, m.angle_x_rad, m.angle_y_rad, q, pos, vel, None, p)
    assert lte.published == n


def test_px4_nav_land_param2_starts_precland_over_mavlink() -> None:
    w = _world(5.0)
    ap = Autopilot(w, "px4")
    face = MavlinkFace(ap)
    gcs = MavCodec(255, 190)
    ap.step(0.3)
    face.on_datagram("gcs", gcs.encode(mavlink.MAVLink_command_long_message(1, 1, mavlink.MAV_CMD_NAV_LAND, 0,
                                                                             0, 2, 0, 0, 0, 0, 0)))
    assert ap.mode.name == "AUTO.PRECLAND" and ap.precland_sim().px4.required
    # and the LANDING_TARGET message goes in through the face, counted
    m = lt.px4_local_ned(np.array([0.0, 0.0, -5.0]), ap.nav.R_e_q, enu_to_ned(ap.nav.p_e_m), 300_000)
    face.on_datagram("api", MavCodec(1, 191).encode(lt.to_message(m)))
    assert face.landing_targets == 1 and ap.precland_sim().pose() is not None
    assert "landing_target=1" in face.status_line()


# ------------------------------------------------------------------------------------- ArduPilot
def _plnd_params(**kw) -> object:
    p = default_params("ardupilot")
    return dataclasses.replace(p, plnd=dataclasses.replace(p.plnd, plnd_enabled=1, plnd_type=1, **kw))


def test_ardupilot_plnd_off_by_default_means_plain_land() -> None:
    assert PlndParams().plnd_enabled == 0
    w = _world(6.0)
    ap = Autopilot(w, "ardupilot")
    ap.step(0.3)
    ap.on_landing_target(lt.ardupilot_body_frd(np.array([0.5, 0.0, -6.0]), ap.nav.R_e_q, 0), ap.t_s)
    assert ap.precland_sim().plnd is None  # PLND_ENABLED = 0: the message is ignored
    assert not ap._precland_flies(Behaviour.LAND)


def test_ardupilot_land_with_plnd_lands_on_the_target() -> None:
    w = _world(6.0)
    ap = Autopilot(w, "ardupilot", _plnd_params())
    ap.step(0.5)
    pad = np.array([1.2, 0.9, 0.0])
    _fly(ap, 0.5, pad, "ardupilot")
    assert ap.request_mode("land")
    _fly(ap, 40.0, pad, "ardupilot")
    assert ap.landed
    tr = w.truth()
    assert math.hypot(tr.p_e_m[0] - pad[0], tr.p_e_m[1] - pad[1]) < 0.3


def test_ardupilot_kf_needs_two_seconds_of_measurements_and_gates_outliers() -> None:
    p = PlndParams(plnd_enabled=1, plnd_type=1)
    pl = ApPrecLand(p, 100.0)
    q = (1.0, 0.0, 0.0, 0.0)
    t = 0.0
    for k in range(int((AP_EKF_INIT_S + 0.5) * 100)):
        t = k * 0.01
        if k % 5 == 0:
            pl.on_landing_target(t, lt.LandingTarget(0, lt.MAV_FRAME_BODY_FRD, 0.0, 0.0, math.sqrt(26.0),
                                                     1.0, 0.0, 5.0, position_valid=True))
        pl.update(t, 0.01, q, [0.0, 0.0, 5.0], [0.0, 0.0, 0.0], 5.0, p)
        if t < AP_EKF_INIT_S - 0.05:
            assert not pl.acquired
    assert pl.acquired
    # body x forward = ENU east for yaw 0: the target 1 m east
    np.testing.assert_allclose(pl.rel_out, [1.0, 0.0], atol=0.02)
    # an outlier is not fused (NIS gate), the 4th in a row is
    pl.outliers = 0
    x0 = pl.kx.x
    pl.on_landing_target(t + 0.01, lt.LandingTarget(0, lt.MAV_FRAME_BODY_FRD, 0.0, 0.0, math.sqrt(34.0),
                                                    3.0, 0.0, 5.0, position_valid=True))
    pl.update(t + 0.01, 0.01, q, [0.0, 0.0, 5.0], [0.0, 0.0, 0.0], 5.0, p)
    assert pl.outliers == 1 and abs(pl.kx.x - x0) < 0.05


def test_ardupilot_refuses_local_ned_and_moving_target_needs_the_option() -> None:
    p = PlndParams(plnd_enabled=1, plnd_type=1)
    pl = ApPrecLand(p, 100.0)
    pl.on_landing_target(0.0, lt.LandingTarget(0, lt.MAV_FRAME_LOCAL_NED, 0.0, 0.0, 5.0, 1.0, 2.0, 0.0, position_valid=True))
    assert pl.wrong_frame == 1 and pl.los is None
    pl.vrel_out = np.array([1.5, -0.5])
    np.testing.assert_allclose(pl.target_velocity([0.5, 0.5, 0.0], p), [0.0, 0.0])  # PLND_OPTIONS = 0
    np.testing.assert_allclose(pl.target_velocity([0.5, 0.5, 0.0], dataclasses.replace(p, plnd_options=1)), [2.0, 0.0])
    np.testing.assert_allclose(pl.target_velocity([0.5, 0.5, 0.0], dataclasses.replace(p, plnd_options=1, plnd_est_type=0)),
                               [0.0, 0.0])  # raw estimator: no target velocity


def test_ardupilot_no_descent_while_farther_than_xy_dist_max() -> None:
    w = _world(6.0)
    ap = Autopilot(w, "ardupilot", _plnd_params(plnd_xy_dist_max=1.0))
    ap.step(0.5)
    pad = np.array([4.0, 0.0, 0.0])
    ap.request_mode("land")
    _fly(ap, 3.0, pad, "ardupilot")  # acquired after 2 s, then > 1 m away: descent paused while it moves over
    pl = ap.precland_sim().plnd
    assert pl.acquired
    sim = ap.precland_sim()
    xy, vz, z, _ = sim.control(0.01)
    err = math.hypot(xy[0] - ap.nav_est.pos[0], xy[1] - ap.nav_est.pos[1])
    assert err > 1.0 and vz == 0.0


def test_ardupilot_params_settable_by_name_over_mavlink() -> None:
    w = _world(5.0)
    ap = Autopilot(w, "ardupilot")
    face = MavlinkFace(ap)
    gcs = MavCodec(255, 190)
    for name, v in (("PLND_ENABLED", 1), ("PLND_TYPE", 1), ("PLND_LAG", 0.08), ("PLND_STRICT", 2)):
        face.on_datagram("gcs", gcs.encode(mavlink.MAVLink_param_set_message(1, 1, name.encode(), float(v),
                                                                              mavlink.MAV_PARAM_TYPE_REAL32)))
    p = ap.params.plnd
    assert (p.plnd_enabled, p.plnd_type, p.plnd_strict) == (1, 1, 2) and p.plnd_lag == pytest.approx(0.08)
    replies = [m for _, raw in face.poll() for m in gcs.decode_datagram(raw) if m.get_type() == "PARAM_VALUE"]
    assert {(m.param_id if isinstance(m.param_id, str) else m.param_id.decode()).rstrip("\x00") for m in replies} >= {
        "PLND_ENABLED", "PLND_TYPE", "PLND_LAG", "PLND_STRICT"}
