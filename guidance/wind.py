"""Wind from the accelerometer, for the drag feed-forward (3.3) - the thesis's "future work".

Thrust acts along body z only, so the body-x/y specific force measured by
the accelerometer (2.19) is the horizontal aerodynamic force per unit mass:
the parasitic drag of (2.13).  Inverting (2.13) per axis gives the airspeed,
``v_air = sgn(d) sqrt(m |d| / mu)`` (the drag points along the relative
wind ``v_w - v``), and the wind is ``v_w = v + v_air``.  A first-order
low-pass (time constant ``tau_s``) removes accelerometer noise and gusts the
feed-forward should not chase.  (3.3) then uses the desired *airspeed*
``v_d - v_w`` instead of the ground speed the thesis had to use.

Horizontal only: the vertical is the height loop's business.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from estimation.rotations import as_matrix


@dataclass
class WindEstimator:
    mass_kg: float
    drag_coeff_q: np.ndarray
    tau_s: float = 3.0
    max_wind_mps: float = 25.0
    wind_e: np.ndarray = field(default_factory=lambda: np.zeros(2))
    t_s: float | None = None
    n: int = 0

    def update(self, t_s: float, R_e_q: Rotation | np.ndarray, accel_q_mps2: np.ndarray, v_e_mps: np.ndarray) -> None:
        """One IMU sample with the attitude (a Rotation or its matrix) and ground velocity estimates at that instant."""
        f = np.asarray(accel_q_mps2, dtype=float)
        v = np.asarray(v_e_mps, dtype=float)
        if not (np.isfinite(f).all() and np.isfinite(v).all()) or f[2] < 3.0:
            return  # on the ground / free fall / corrupt: no thrust, the model does not apply
        d_e = (as_matrix(R_e_q) @ np.array([f[0], f[1], 0.0]))[:2]  # horizontal drag per unit mass, E
        mu = np.abs(np.asarray(self.drag_coeff_q, dtype=float)[:2])
        if np.any(mu <= 0):
            return
        v_air = np.sign(d_e) * np.sqrt(self.mass_kg * np.abs(d_e) / mu)  # (2.13) inverted
        w = v[:2] + v_air
        if not np.isfinite(w).all() or float(np.hypot(*w)) > self.max_wind_mps:
            return
        if self.t_s is None:
            self.wind_e = w
        else:
            dt = t_s - self.t_s
            if dt <= 0:
                return
            a = min(1.0, dt / self.tau_s)
            self.wind_e = self.wind_e + a * (w - self.wind_e)
        self.t_s = t_s
        self.n += 1

    def airspeed_for(self, v_d_e: np.ndarray) -> np.ndarray:
        """Desired airspeed (2-D) for a desired ground velocity: what (3.3) should balance."""
        return np.asarray(v_d_e, dtype=float)[:2] - self.wind_e

    @property
    def speed_mps(self) -> float:
        return float(math.hypot(*self.wind_e))
