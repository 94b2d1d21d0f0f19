"""The view offset (guidance/view.py): where to hold P_r so a leaning body-fixed camera sees the pad."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from guidance.inversion import G_MPS2, invert
from guidance.view import view_offset_q0


def test_offset_by_hand():
    # Leaning towards -x (the wind blows towards +x) with u_f = 5.9 m/s^2: the pad is held at
    # +0.8 * 10 * 5.9 / g = +4.813 m, i.e. downwind of the vehicle, which sits upwind.
    off = view_offset_q0(10.0, np.array([-5.9, 0.0]), 0.8, 6.0)
    assert off == pytest.approx([0.8 * 10.0 * 5.9 / G_MPS2, 0.0])
    assert np.linalg.norm(view_offset_q0(20.0, np.array([-5.9, 0.0]), 1.0, 6.0)) == pytest.approx(6.0)
    assert np.all(view_offset_q0(0.0, np.array([-5.9, 3.0]), 0.8, 6.0) == 0.0)  # on the deck: above the pad
    assert np.all(view_offset_q0(10.0, np.array([-5.9, 3.0]), 0.0, 6.0) == 0.0)  # disabled: the thesis
    assert np.all(view_offset_q0(10.0, np.array([np.nan, 3.0]), 0.8, 6.0) == 0.0)


@pytest.mark.parametrize("u", [(-5.9, 0.0), (2.0, -3.5), (0.5, 4.0)])
def test_fraction_one_puts_the_pad_on_the_optical_axis(u):
    """The camera looks along body -z; at the attitude (3.1)-(3.2) gives for u_f, P_r = (offset, -h) lies on it."""
    h = 8.0
    inv = invert(u[0], u[1], 0.0, math.radians(60.0))
    R = Rotation.from_euler("ZYX", [0.0, inv.pitch_rad, inv.roll_rad])  # Q0 (yaw 0)
    axis = R.apply([0.0, 0.0, -1.0])
    p_r = np.array([*view_offset_q0(h, np.array(u), 1.0, 50.0), -h])
    assert np.allclose(np.cross(axis, p_r / np.linalg.norm(p_r)), 0.0, atol=1e-9) and axis @ p_r > 0


def test_only_the_lean_beyond_the_free_tilt_is_compensated():
    u = np.array([0.0, -G_MPS2 * math.tan(math.radians(31.0))])  # 10 m/s of wind: 31 deg
    off = view_offset_q0(10.0, u, 1.0, 50.0, math.radians(12.0))
    # 10 * (tan 31 - tan 12) = 10 * (0.60086 - 0.21256) = 3.883 m, the pad downwind (+y here)
    assert off == pytest.approx([0.0, 3.883], abs=1e-3)
    calm = np.array([G_MPS2 * math.tan(math.radians(9.0)), 0.0])  # the thesis's 5 m/s: 9 deg
    assert np.all(view_offset_q0(10.0, calm, 1.0, 50.0, math.radians(12.0)) == 0.0)
