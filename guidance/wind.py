"""Wind from the accelerometer, for the drag feed-forward (3.3) - the thesis's "future work".

Thrust acts along body z only, so the body-x/y specific force measured by
the accelerometer (2.19) is the horizontal aerodynamic force per unit mass:
the parasitic drag of (2.13), acting per body axis on the body-frame
airspeed (as sitl/vehicle.py models it).  Inverting (2.13) per body axis gives
the body-x/y airspeed components ``b = sgn(f) sqrt(m |f| / mu)`` (the drag
points along the relative wind ``v_w - v``); with no vertical wind they fix
the horizontal relative wind ``a`` through the attitude, and the wind is
``v_w = v + a``.  A first-order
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
        f0, f1, f2 = np.asarray(accel_q_mps2, dtype=float).reshape(3).tolist()
        v0, v1, v2 = np.asarray(v_e_mps, dtype=float).reshape(3).tolist()
        if not (math.isfinite(f0) and math.isfinite(f1) and math.isfinite(f2) and math.isfinite(v0)
                and math.isfinite(v1) and math.isfinite(v2)) or f2 < 3.0:
            return  # on the ground / free fall / corrupt: no thrust, the model does not apply
        mu0, mu1 = abs(float(self.drag_coeff_q[0])), abs(float(self.drag_coeff_q[1]))
        if mu0 <= 0 or mu1 <= 0:
            return
        # (2.13) inverted per body axis: the body-x/y airspeed components (air relative to the vehicle).
        b0 = math.copysign(math.sqrt(self.mass_kg * abs(f0) / mu0), f0)
        b1 = math.copysign(math.sqrt(self.mass_kg * abs(f1) / mu1), f1)
        # Those are the body-x/y projections of the air-relative velocity a = v_w - v.  With no
        # vertical wind, a_z = -v_z is known, so the horizontal a solves a 2x2 system:
        # b_xy = M a_xy + c a_z, M = (R^T)[:2, :2].  Rotating the body force into E and inverting
        # per E axis instead (as if level) under-reads the airspeed by cos(tilt)^1.5 (-20 % at 30 deg).
        (r00, r01, _), (r10, r11, _), (r20, r21, _) = as_matrix(R_e_q).tolist()
        m00, m01, m10, m11 = r00, r10, r01, r11  # M = (R^T)[:2, :2]: R^T[i, j] = R[j, i]
        det = m00 * m11 - m01 * m10  # = cos(tilt) for any yaw
        if abs(det) < 0.25:  # tilted beyond ~75 deg: the projection is ill-posed
            return
        r0 = b0 + r20 * v2
        r1 = b1 + r21 * v2
        w0 = v0 + (m11 * r0 - m01 * r1) / det  # 2x2 solve
        w1 = v1 + (m00 * r1 - m10 * r0) / det
        if not (math.isfinite(w0) and math.isfinite(w1)) or math.hypot(w0, w1) > self.max_wind_mps:
            return
        if self.t_s is None:
            self.wind_e = np.array([w0, w1])
        else:
            dt = t_s - self.t_s
            if dt <= 0:
                return
            a = min(1.0, dt / self.tau_s)
            e0, e1 = self.wind_e.tolist()
            self.wind_e = np.array([e0 + a * (w0 - e0), e1 + a * (w1 - e1)])
        self.t_s = t_s
        self.n += 1

    def airspeed_for(self, v_d_e: np.ndarray) -> np.ndarray:
        """Desired airspeed (2-D) for a desired ground velocity: what (3.3) should balance."""
        return np.asarray(v_d_e, dtype=float)[:2] - self.wind_e

    @property
    def speed_mps(self) -> float:
        return float(math.hypot(*self.wind_e))
