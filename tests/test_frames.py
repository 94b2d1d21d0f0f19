"""NED/FRD <-> ENU/FLU conversions: the only boundary between MAVLink and precland."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from companion import frames


def test_ned_enu_vectors():
    np.testing.assert_allclose(frames.ned_to_enu([1.0, 2.0, 3.0]), [2.0, 1.0, -3.0])
    np.testing.assert_allclose(frames.enu_to_ned(frames.ned_to_enu([1.0, 2.0, 3.0])), [1.0, 2.0, 3.0])
    np.testing.assert_allclose(frames.frd_to_flu([1.0, 2.0, 3.0]), [1.0, -2.0, -3.0])


def test_level_attitude_facing_north():
    # MAVLink identity quaternion: level, nose north.  In ENU that is yaw = +90 deg.
    R = frames.mavlink_quat_to_R_e_q([1.0, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(R.apply([1.0, 0.0, 0.0]), [0.0, 1.0, 0.0], atol=1e-12)  # nose -> north
    np.testing.assert_allclose(R.apply([0.0, 0.0, 1.0]), [0.0, 0.0, 1.0], atol=1e-12)  # up stays up
    yaw_enu = R.as_euler("ZYX")[0]
    assert yaw_enu == pytest.approx(math.pi / 2)


def test_roll_right_is_positive_in_both():
    # A positive NED roll is right wing down; after conversion the body's right side
    # (FLU -y) must point below the horizon in ENU.
    q = Rotation.from_euler("ZYX", [0.0, 0.0, math.radians(10)])  # NED yaw, pitch, roll
    R = frames.R_ned_frd_to_R_enu_flu(q)
    right_flu = np.array([0.0, -1.0, 0.0])
    assert R.apply(right_flu)[2] < 0  # right wing down in ENU


def test_round_trip_random_quaternions():
    rng = np.random.default_rng(1)
    for _ in range(50):
        R = Rotation.random(random_state=rng)
        q = frames.R_e_q_to_mavlink_quat(R)
        back = frames.mavlink_quat_to_R_e_q(q)
        assert (back.inv() * R).magnitude() < 1e-9


def test_yaw_maps():
    assert frames.yaw_ned_to_enu(0.0) == pytest.approx(math.pi / 2)
    assert frames.yaw_ned_to_enu(math.pi / 2) == pytest.approx(0.0)
    assert frames.yaw_enu_to_ned(frames.yaw_ned_to_enu(0.3)) == pytest.approx(0.3)


def test_georef_round_trip_and_scale():
    ref = frames.GeoRef(43.47, -80.54, 300.0)
    p = ref.to_enu(43.47 + 0.001, -80.54 + 0.001, 310.0)
    assert p[1] == pytest.approx(111.1, rel=0.01)  # ~111 m per milli-degree of latitude
    assert p[0] == pytest.approx(111.3 * math.cos(math.radians(43.47)), rel=0.01)
    assert p[2] == pytest.approx(10.0)
    lat, lon, alt = ref.to_geodetic(p)
    assert lat == pytest.approx(43.471, abs=1e-9)
    assert lon == pytest.approx(-80.539, abs=1e-9)
    assert alt == pytest.approx(310.0)


def test_wrap_pi():
    assert frames.wrap_pi(3 * math.pi) == pytest.approx(math.pi)
    assert frames.wrap_pi(-math.pi / 2 - 2 * math.pi) == pytest.approx(-math.pi / 2)
