"""Integrator seeding across the inertial / relative switch (3.19)."""

import math

import numpy as np
import pytest

from guidance.inversion import rot2
from guidance.switching import rotate_integrator, seed_integrator


@pytest.mark.parametrize("psi", [0.0, 0.3, -1.2, math.pi / 2, 3.0])
def test_rotation_is_3_19_and_inverts(psi):
    i_e = np.array([0.7, -0.2])
    i_r = rotate_integrator(i_e, psi, to_relative=True)
    assert np.allclose(i_r, rot2(psi) @ i_e)
    assert np.allclose(rotate_integrator(i_r, psi, to_relative=False), i_e)
    assert np.linalg.norm(i_r) == pytest.approx(np.linalg.norm(i_e))


def test_wind_effort_points_the_same_way_in_E_after_the_switch():
    # Wind pushes west: the inertial integrator leans east (+x_E).  Vehicle faces north (psi=90 deg):
    # east is to the vehicle's right, i.e. -y in Q0.
    i_e = np.array([1.0, 0.0])
    i_r = rotate_integrator(i_e, math.pi / 2, True)
    assert np.allclose(i_r, [0.0, -1.0], atol=1e-12)


def test_seeding_preserves_integral_effort_between_different_gains():
    i_e = np.array([2.0, 1.0])
    k_e, k_r = 0.15, 0.3
    i_r = seed_integrator(i_e, 0.4, True, k_e, k_r)
    assert np.allclose(k_r * i_r, rot2(0.4) @ (k_e * i_e))
    back = seed_integrator(i_r, 0.4, False, k_r, k_e)
    assert np.allclose(back, i_e)
