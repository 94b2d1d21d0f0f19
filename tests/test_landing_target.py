"""LANDING_TARGET encoding (companion/landing_target.py): what each autopilot reconstructs is where the pad is."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from companion import landing_target as lt
from companion.frames import R_ENU_NED, R_enu_flu_to_R_ned_frd, frd_to_flu
from companion.mavlink_codec import MavCodec


def _att(yaw_deg: float, roll_deg: float = 0.0, pitch_deg: float = 0.0) -> Rotation:
    return Rotation.from_euler("ZYX", [yaw_deg, pitch_deg, roll_deg], degrees=True)


def _q0(p_e: np.ndarray, R: Rotation) -> np.ndarray:
    """E vector -> Q0 of attitude R (inverse of what the tracker's compensation gives)."""
    yaw = math.atan2(R.as_matrix()[1, 0], R.as_matrix()[0, 0])
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, s, 0], [-s, c, 0], [0, 0, 1.0]]) @ p_e


def test_ardupilot_body_frd_level_north_facing() -> None:
    R = _att(90.0)  # ENU yaw 90 = nose north
    p_e = np.array([0.0, 1.0, -5.0])  # pad 1 m north (ahead), 5 m below
    m = lt.ardupilot_body_frd(_q0(p_e, R), R, 123)
    assert m is not None and m.position_valid and m.frame == lt.MAV_FRAME_BODY_FRD
    np.testing.assert_allclose(m.xyz_m, [1.0, 0.0, 5.0], atol=1e-9)
    assert m.distance_m == pytest.approx(math.sqrt(26.0))
    # east of a north-facing vehicle is to its right (+y FRD)
    m2 = lt.ardupilot_body_frd(_q0(np.array([2.0, 0.0, -5.0]), R), R, 0)
    np.testing.assert_allclose(m2.xyz_m, [0.0, 2.0, 5.0], atol=1e-9)


@pytest.mark.parametrize("roll,pitch,yaw", [(10.0, 0.0, 30.0), (-8.0, 12.0, -135.0), (20.0, -15.0, 170.0)])
def test_ardupilot_reconstruction_recovers_the_pad(roll: float, pitch: float, yaw: float) -> None:
    """AC_PrecLand: Tbn * (x, y, z)/distance * distance must be the NED offset to the pad."""
    R = _att(yaw, roll, pitch)
    p_e = np.array([1.3, -0.7, -6.0])
    m = lt.ardupilot_body_frd(_q0(p_e, R), R, 0)
    Tbn = R_enu_flu_to_R_ned_frd(R)  # body FRD -> NED, as ArduPilot's get_rotation_body_to_ned
    los_ned = Tbn.apply(m.xyz_m / m.distance_m) * m.distance_m
    np.testing.assert_allclose(los_ned, R_ENU_NED.apply(p_e), atol=1e-9)


def test_ray_is_expressed_in_the_attitude_the_autopilot_applies() -> None:
    R_cap, R_now = _att(40.0, 5.0, 0.0), _att(42.0, -3.0, 6.0)
    p_e = np.array([0.5, 0.5, -4.0])
    m = lt.ardupilot_body_frd(_q0(p_e, R_cap), R_cap, 0, R_e_q_apply=R_now)
    np.testing.assert_allclose(R_now.apply(frd_to_flu(m.xyz_m)), p_e, atol=1e-9)


def test_px4_local_ned_is_vehicle_plus_offset() -> None:
    R = _att(0.0, 4.0, -3.0)
    p_e = np.array([0.0, 1.0, -5.0])  # 1 m north, 5 m below
    m = lt.px4_local_ned(_q0(p_e, R), R, np.array([10.0, 20.0, -5.0]), 5_000_000)
    assert m.position_valid and m.frame == lt.MAV_FRAME_LOCAL_NED and m.time_usec == 5_000_000
    np.testing.assert_allclose(m.xyz_m, [11.0, 20.0, 0.0], atol=1e-9)


@pytest.mark.parametrize("sens_rot", [0, 2, 5])
def test_px4_irlock_angles_through_ltes_ray(sens_rot: int) -> None:
    """LTE: ray = R_att * S * (pos_x, pos_y, 1), scaled so its z is dist_bottom: the NED offset."""
    R = _att(-60.0, 7.0, -4.0)
    p_e = np.array([-0.8, 1.1, -5.0])
    m = lt.px4_irlock_angles(_q0(p_e, R), R, 0, sens_rot=sens_rot)
    assert not m.position_valid
    ray = R_enu_flu_to_R_ned_frd(R).apply(lt.px4_sensor_rotation(sens_rot) @ np.array([m.angle_x_rad, m.angle_y_rad, 1.0]))
    dist_bottom = 5.0
    rel = ray / ray[2] * dist_bottom
    np.testing.assert_allclose(rel, R_ENU_NED.apply(p_e), atol=1e-9)


def test_px4_stock_sensor_rotation_swaps_axes() -> None:
    R = _att(90.0)
    m = lt.px4_irlock_angles(_q0(np.array([0.0, 1.0, -5.0]), R), R, 0)  # pad ahead, LTEST_SENS_ROT = 2 (yaw 90)
    assert m.angle_x_rad == pytest.approx(0.0, abs=1e-12) and m.angle_y_rad == pytest.approx(-0.2)


def test_target_not_below_is_not_sent() -> None:
    R = _att(0.0)
    assert lt.ardupilot_body_frd(np.array([1.0, 0.0, 0.5]), R, 0) is None
    assert lt.px4_irlock_angles(np.array([1.0, 0.0, 0.0]), R, 0) is None
    assert lt.px4_local_ned(np.array([np.nan, 0.0, -3.0]), R, np.zeros(3), 0) is None


def test_wire_round_trip() -> None:
    R = _att(10.0, 3.0, 2.0)
    m = lt.ardupilot_body_frd(np.array([0.3, -0.2, -4.0]), R, 1_234_567_890, R_q0_m=Rotation.from_euler("z", 20, degrees=True))
    a, b = MavCodec(1, 191), MavCodec(1, 1)
    out = b.decode_datagram(a.encode(lt.to_message(m)))
    back = lt.from_message(out[0])
    assert back.time_usec == m.time_usec and back.frame == m.frame and back.position_valid
    np.testing.assert_allclose(back.xyz_m, m.xyz_m, rtol=1e-6)
    assert back.distance_m == pytest.approx(m.distance_m, rel=1e-6)
    np.testing.assert_allclose(back.q_wxyz, m.q_wxyz, atol=1e-6)
