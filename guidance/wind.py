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
        # Scalar math on two axes: this runs at IMU rate and numpy's per-call overhead was most of it.
        f0, f1, f2 = (float(c) for c in np.asarray(accel_q_mps2, dtype=float).reshape(3))
        v = np.asarray(v_e_mps, dtype=float)
        v0, v1 = float(v[0]), float(v[1])
        if not (all(map(math.isfinite, (f0, f1, f2))) and np.isfinite(v).all()) or f2 < 3.0:
            return  # on the ground / free fall / corrupt: no thrust, the model does not apply
        M = as_matrix(R_e_q)
        d = (M[0, 0] * f0 + M[0, 1] * f1, M[1, 0] * f0 + M[1, 1] * f1)  # horizontal drag per unit mass, E
        mu = (abs(float(self.drag_coeff_q[0])), abs(float(self.drag_coeff_q[1])))
        if mu[0] <= 0 or mu[1] <= 0:
            return
        # (2.13) inverted: v_air = sgn(d) sqrt(m |d| / mu)
        w0, w1 = (vi + math.copysign(math.sqrt(self.mass_kg * abs(di) / mi), di) if di != 0.0 else vi
                  for vi, di, mi in ((v0, d[0], mu[0]), (v1, d[1], mu[1])))
        if not (math.isfinite(w0) and math.isfinite(w1)) or math.hypot(w0, w1) > self.max_wind_mps:
            return
        w = np.array([w0, w1])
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
