"""Roll / pitch inversion (3.1)-(3.2) round trip, tilt limit, drag feed-forward (3.3)."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from guidance.inversion import G_MPS2, accel_from_attitude, drag_feedforward, invert, roll_pitch_from_accel, rot2


@pytest.mark.parametrize("seed", range(30))
def test_round_trip_attitude_to_accel_and_back(seed):
    rng = np.random.default_rng(seed)
    phi, theta = rng.uniform(-0.6, 0.6, 2)
    a_t = rng.uniform(5, 15)
    acc = accel_from_attitude(phi, theta, a_t)
    phi2, theta2 = roll_pitch_from_accel(acc[0], acc[1], a_t)
    assert phi2 == pytest.approx(phi, abs=1e-12) and theta2 == pytest.approx(theta, abs=1e-12)


@pytest.mark.parametrize("seed", range(30))
def test_invert_realises_the_demand_exactly_with_scipy_attitude(seed):
    rng = np.random.default_rng(seed)
    ux, uy, az = rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(-2, 2)
    inv = invert(ux, uy, az, math.radians(45))
    assert not inv.tilt_limited
    # Body z of R_e_q = Rz Ry Rx (yaw 0 -> E == Q0), times specific thrust, minus gravity.
    R = Rotation.from_euler("ZYX", [0.0, inv.pitch_rad, inv.roll_rad])
    acc = R.apply([0, 0, inv.specific_thrust_mps2]) - [0, 0, G_MPS2]
    assert np.allclose(acc, [ux, uy, az], atol=1e-9)
    # (3.26)'s 1/(cos phi cos theta) boost
    assert inv.specific_thrust_mps2 == pytest.approx((G_MPS2 + az) / (math.cos(inv.roll_rad) * math.cos(inv.pitch_rad)))


def test_signs_positive_pitch_forward_positive_roll_right():
    inv = invert(2.0, 0.0, 0.0, math.radians(30))
    assert inv.pitch_rad > 0 and abs(inv.roll_rad) < 1e-12
    inv = invert(0.0, 2.0, 0.0, math.radians(30))  # +y = left needs negative roll in FLU
    assert inv.roll_rad < 0


def test_tilt_limit_keeps_vertical_and_direction():
    inv = invert(30.0, 40.0, 0.0, math.radians(20))
    assert inv.tilt_limited
    tilt = math.acos(math.cos(inv.roll_rad) * math.cos(inv.pitch_rad))
    assert tilt == pytest.approx(math.radians(20), abs=1e-9)
    R = Rotation.from_euler("ZYX", [0.0, inv.pitch_rad, inv.roll_rad])
    acc = R.apply([0, 0, inv.specific_thrust_mps2]) - [0, 0, G_MPS2]
    assert acc[2] == pytest.approx(0.0, abs=1e-9)
    assert math.atan2(acc[1], acc[0]) == pytest.approx(math.atan2(40, 30))


def test_nan_demand_is_level_hover_not_nan():
    inv = invert(float("nan"), 0.0, 0.0, 0.5)
    assert (inv.roll_rad, inv.pitch_rad, inv.specific_thrust_mps2) == (0.0, 0.0, G_MPS2)


def test_drag_feedforward_balances_2_13():
    mu = np.array([0.1, 0.2, 0.3])
    u = drag_feedforward(np.array([3.0, -2.0]), mu, 1.6)
    assert np.allclose(u, [0.1 * 9 / 1.6, -0.2 * 4 / 1.6])


def test_rot2_is_the_thesis_matrix_E_to_Q0():
    # Vehicle yawed +90 deg (facing north): a northward vector is "forward" in Q0.
    assert np.allclose(rot2(math.pi / 2) @ [0.0, 1.0], [1.0, 0.0])
