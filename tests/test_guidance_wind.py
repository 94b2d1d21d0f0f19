"""Wind from the accelerometer (guidance/wind.py): inverts the drag model (2.13)."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from guidance.wind import WindEstimator

MU = np.array([0.1, 0.1, 0.15])
M = 1.6


def _specific_force(R: Rotation, v_e: np.ndarray, wind_e: np.ndarray) -> np.ndarray:
    v_air = wind_e - v_e
    drag = np.sign(v_air) * MU * v_air * v_air  # (2.13), level vehicle: mu_E = mu_Q
    return np.array([0.0, 0.0, 9.80665]) + R.inv().apply(drag / M)


@pytest.mark.parametrize("yaw", [0.0, 1.0, -2.5])
def test_recovers_a_steady_wind_at_any_heading(yaw):
    rng = np.random.default_rng(0)
    wind = np.array([3.0, -4.0, 0.0])
    v = np.array([1.5, 0.5, 0.0])
    R = Rotation.from_euler("z", yaw)
    est = WindEstimator(M, MU, tau_s=0.5)
    for k in range(500):
        f = _specific_force(R, v, wind) + rng.normal(0, 0.05, 3)
        est.update(k * 0.01, R, f, v)
    assert np.allclose(est.wind_e, wind[:2], atol=0.15)
    assert np.allclose(est.airspeed_for(v[:2]), v[:2] - wind[:2], atol=0.15)


def test_ignores_ground_contact_and_garbage():
    est = WindEstimator(M, MU)
    est.update(0.0, Rotation.identity(), np.array([0.0, 0.0, 0.5]), np.zeros(3))  # no thrust
    est.update(0.1, Rotation.identity(), np.array([np.nan, 0.0, 9.8]), np.zeros(3))
    assert est.n == 0 and np.all(est.wind_e == 0)
