"""MAVLink <-> measurement conversions: frames, units, time mapping, bad values."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from companion import telemetry as tm
from companion.frames import GeoRef, R_e_q_to_mavlink_quat
from companion.mavlink_codec import mavlink
from estimation.measurements import Phase, Setpoint


def shift(offset: float):
    return lambda t: t - offset  # autopilot clock runs `offset` ahead of ours


def never(_t: float) -> None:
    return None


def test_attitude_quaternion_to_enu_flu_and_mapped_time() -> None:
    # Heading north (NED yaw 0) and pitched nose-up 10 deg: in ENU that is yaw +90 deg, pitch -10 deg about FLU y.
    R_ned_frd = Rotation.from_euler("ZYX", [0.0, math.radians(10), 0.0])
    w, x, y, z = R_ned_frd.as_quat()[[3, 0, 1, 2]]
    msg = mavlink.MAVLink_attitude_quaternion_message(12_345, w, x, y, z, 0.1, 0.2, 0.3, [0, 0, 0, 0])
    s = tm.attitude_from_quaternion(msg, shift(2.0))
    assert s is not None and s.t_s == pytest.approx(10.345)
    fwd_e = s.R_e_q.apply([1.0, 0.0, 0.0])
    assert fwd_e == pytest.approx([0.0, math.cos(math.radians(10)), math.sin(math.radians(10))], abs=1e-9)
    assert s.rates_q_radps == pytest.approx([0.1, -0.2, -0.3])


def test_attitude_rejects_unsynced_nan_and_non_unit() -> None:
    msg = mavlink.MAVLink_attitude_quaternion_message(1, 1, 0, 0, 0, 0, 0, 0, [0, 0, 0, 0])
    assert tm.attitude_from_quaternion(msg, never) is None
    bad = mavlink.MAVLink_attitude_quaternion_message(1, math.nan, 0, 0, 0, 0, 0, 0, [0, 0, 0, 0])
    assert tm.attitude_from_quaternion(bad, shift(0)) is None
    big = mavlink.MAVLink_attitude_quaternion_message(1, 2.0, 0, 0, 0, 0, 0, 0, [0, 0, 0, 0])
    assert tm.attitude_from_quaternion(big, shift(0)) is None


def test_highres_imu_specific_force_at_rest_is_plus_g_up() -> None:
    msg = mavlink.MAVLink_highres_imu_message(5_000_000, 0.1, 0.2, -9.81, 0.01, 0.02, 0.03, 0, 0, 0, 1013, 0, 0, 20, 0x3F, 0)
    s = tm.imu_from_highres(msg, shift(0.0))
    assert s.t_s == pytest.approx(5.0)
    assert s.accel_q_mps2 == pytest.approx([0.1, -0.2, 9.81])
    assert s.gyro_q_radps == pytest.approx([0.01, -0.02, -0.03])


def test_local_position_ned_to_enu() -> None:
    msg = mavlink.MAVLink_local_position_ned_message(1000, 1.0, 2.0, -3.0, 0.1, 0.2, -0.3)
    s = tm.nav_from_local_position(msg, shift(0.0))
    assert s.p_e_m == pytest.approx([2.0, 1.0, 3.0])
    assert s.v_e_mps == pytest.approx([0.2, 0.1, 0.3])


def test_global_positions_share_the_home_frame() -> None:
    home = GeoRef(47.3977, 8.5456, 488.0)
    lat, lon, alt = home.to_geodetic(np.array([10.0, -20.0, 5.0]))
    msg = mavlink.MAVLink_global_position_int_message(2000, int(round(lat * 1e7)), int(round(lon * 1e7)), int(alt * 1e3), 5000, 100, -200, -50, 9000)
    nav = tm.nav_from_global_position(msg, home, shift(0.0))
    assert nav.p_e_m == pytest.approx([10.0, -20.0, 5.0], abs=0.02)  # 1e-7 deg quantisation ~1 cm
    assert nav.v_e_mps == pytest.approx([-2.0, 1.0, 0.5])
    tgt = tm.target_from_global_position(msg, home, t_rx_s=99.0)
    assert tgt.t_s == 99.0 and tgt.p_e_m == pytest.approx(nav.p_e_m)
    nofix = mavlink.MAVLink_global_position_int_message(2000, 0, 0, 0, 0, 0, 0, 0, 0)
    assert tm.target_from_global_position(nofix, home, 1.0) is None
    ref = tm.georef_from_global(msg)
    assert ref.alt_m == pytest.approx(alt - 5.0)


def test_follow_target_with_and_without_velocity() -> None:
    home = GeoRef(47.0, 8.0, 400.0)
    lat, lon, alt = home.to_geodetic(np.array([3.0, 4.0, 1.0]))
    kw = dict(timestamp=1, lat=int(round(lat * 1e7)), lon=int(round(lon * 1e7)), alt=alt, vel=[1.0, 2.0, 0.0],
              acc=[0, 0, 0], attitude_q=[1, 0, 0, 0], rates=[0, 0, 0], position_cov=[0, 0, 0], custom_state=0)
    s = tm.target_from_follow_target(mavlink.MAVLink_follow_target_message(est_capabilities=0b11, **kw), home, 5.0)
    assert s.p_e_m == pytest.approx([3.0, 4.0, 1.0], abs=0.02) and s.v_e_mps == pytest.approx([2.0, 1.0, 0.0])
    s2 = tm.target_from_follow_target(mavlink.MAVLink_follow_target_message(est_capabilities=0b01, **kw), home, 5.0)
    assert s2.v_e_mps is None


def test_baro_and_range() -> None:
    # monotonic (raw baro) 511.0, relative (fused) 12.5: the barometer is what the height filter gets
    alt = mavlink.MAVLink_altitude_message(3_000_000, 511.0, 500.0, 12.0, 12.5, 0.0, 0.0)
    b = tm.baro_from_altitude(alt, shift(1.0), mono_ref_m=498.0)
    assert b.alt_m == pytest.approx(13.0) and b.t_s == pytest.approx(2.0)
    assert tm.pressure_altitude_m(1013.25 - 1.2, 1013.25) == pytest.approx(10.0, rel=0.03)
    sp = mavlink.MAVLink_scaled_pressure_message(1000, 1000.0, 0.0, 2000, 0)
    assert tm.baro_from_scaled_pressure(sp, 1000.0, shift(0)).alt_m == pytest.approx(0.0)

    def ds(cur: int, orient: int = mavlink.MAV_SENSOR_ROTATION_PITCH_270):
        return mavlink.MAVLink_distance_sensor_message(4000, 20, 700, cur, 0, 0, orient, 0)

    r = tm.range_from_distance_sensor(ds(345), shift(0))
    assert r.distance_m == pytest.approx(3.45) and r.min_m == pytest.approx(0.2) and r.max_m == pytest.approx(7.0)
    assert tm.range_from_distance_sensor(ds(701), shift(0)).distance_m is None  # ArduPilot: max + 1 = no echo
    assert tm.range_from_distance_sensor(ds(345, orient=0), shift(0)) is None  # forward-looking: not ours


def _sp(**kw) -> Setpoint:
    base = dict(t_s=0.0, roll_rad=0.0, pitch_rad=0.0, yaw_rate_radps=0.0, thrust_norm=0.55, phase=Phase.TRACKING)
    base.update(kw)
    return Setpoint(**base)


def test_extended_sys_state_landed_state_is_stamped_at_arrival_and_bad_values_refused() -> None:
    from estimation.measurements import LANDED_ON_GROUND

    msg = mavlink.MAVLink_extended_sys_state_message(mavlink.MAV_VTOL_STATE_UNDEFINED, mavlink.MAV_LANDED_STATE_ON_GROUND)
    s = tm.landed_state_from_extended_sys_state(msg, 12.5)
    assert s is not None and s.t_s == 12.5 and s.landed_state == LANDED_ON_GROUND == mavlink.MAV_LANDED_STATE_ON_GROUND
    bad = mavlink.MAVLink_extended_sys_state_message(0, 9)
    assert tm.landed_state_from_extended_sys_state(bad, 1.0) is None


def test_setpoint_to_set_attitude_target_px4() -> None:
    R = Rotation.from_euler("ZYX", [0.3, 0.1, -0.05])
    m = tm.set_attitude_target(_sp(R_e_q_target=R), time_boot_ms=1234, target_system=1, target_component=1, yaw_enu_rad=0.0)
    assert m.q == pytest.approx(R_e_q_to_mavlink_quat(R))
    assert m.thrust == pytest.approx(0.55)
    assert m.type_mask == 7  # attitude + thrust, no body rates
    m2 = tm.set_attitude_target(_sp(yaw_rate_radps=0.2), time_boot_ms=1, target_system=1, target_component=1, yaw_enu_rad=1.0)
    assert m2.type_mask == 3 and m2.body_yaw_rate == pytest.approx(-0.2)  # FLU yaw rate -> FRD
    # roll/pitch about the current yaw when the core gives no full attitude
    got = tm.setpoint_R_e_q(_sp(roll_rad=0.1, pitch_rad=0.2), yaw_enu_rad=1.0)
    assert got.as_euler("ZYX") == pytest.approx([1.0, 0.2, 0.1])


def test_setpoint_thrust_as_climb_rate_and_nan_safety() -> None:
    kw = dict(time_boot_ms=1, target_system=1, target_component=1, yaw_enu_rad=0.0, thrust_mode="climb_rate", max_climb_mps=2.0, max_descent_mps=1.0)
    assert tm.set_attitude_target(_sp(climb_rate_mps=0.0), **kw).thrust == pytest.approx(0.5)
    assert tm.set_attitude_target(_sp(climb_rate_mps=1.0), **kw).thrust == pytest.approx(0.75)
    assert tm.set_attitude_target(_sp(climb_rate_mps=-0.5), **kw).thrust == pytest.approx(0.25)
    assert tm.set_attitude_target(_sp(climb_rate_mps=-9.0), **kw).thrust == pytest.approx(0.0)
    bad = tm.set_attitude_target(_sp(thrust_norm=math.nan, roll_rad=math.nan), time_boot_ms=1, target_system=1, target_component=1, yaw_enu_rad=0.0)
    assert all(math.isfinite(c) for c in bad.q) and bad.thrust == 0.0
    over = tm.set_attitude_target(_sp(thrust_norm=1.7), time_boot_ms=1, target_system=1, target_component=1, yaw_enu_rad=0.0)
    assert over.thrust == 1.0


def test_reference_pressure_inverts_pressure_altitude() -> None:
    p_ref = tm.reference_pressure_hpa(1000.0, 12.0)
    assert tm.pressure_altitude_m(1000.0, p_ref) == pytest.approx(12.0, abs=1e-6)
    assert p_ref > 1000.0  # the reference level is below: higher pressure
