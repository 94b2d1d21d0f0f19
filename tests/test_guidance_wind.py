"""Wind from the accelerometer (guidance/wind.py): inverts the drag model (2.13)."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from guidance.wind import WindEstimator

MU = np.array([0.1, 0.1, 0.15])
M = 1.6


def _specific_force(R: Rotation, v_e: np.ndarray, wind_e: np.ndarray, thrust_n: float = 9.80665 * M) -> np.ndarray:
    """(2.13) as sitl/vehicle.py applies it: per body axis, on the body-frame airspeed; thrust on body z."""
    b = R.inv().apply(wind_e - v_e)
    drag_q = np.sign(b) * MU * b * b
    return (drag_q + np.array([0.0, 0.0, thrust_n])) / M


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


@pytest.mark.parametrize("ypr_deg", [(0.0, 30.0, 0.0), (60.0, 25.0, -20.0), (-120.0, -35.0, 10.0)])
def test_recovers_a_strong_wind_while_tilted(ypr_deg):
    """Leaning into 10 m/s: the body-x/y drag is the projection of the airspeed, not the level drag.

    Inverting as if level (rotate the body force into E, invert per E axis) reads
    v cos(tilt)^1.5: 8.1 instead of 10 m/s at 30 deg.
    """
    wind = np.array([10.0, -2.0, 0.0])
    v = np.array([0.5, 1.0, -0.4])  # descending too: the vertical airspeed projects into body x/y
    R = Rotation.from_euler("ZYX", ypr_deg, degrees=True)
    est = WindEstimator(M, MU, tau_s=0.5)
    est.update(0.0, R, _specific_force(R, v, wind, thrust_n=20.0), v)
    assert np.allclose(est.wind_e, wind[:2], atol=1e-9)
