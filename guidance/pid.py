"""A two-axis PID with a bounded integral: the building block of (3.12)-(3.13) and (3.16)-(3.17)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


@dataclass
class Pid2:
    """u = K_p e + K_d de + K_i int(e) for a 2-vector error; integral effort bounded (anti-windup)."""

    k_p: float
    k_i: float
    k_d: float
    integrator_limit: float  # bound on |K_i * I| per axis, m/s^2
    integral: np.ndarray = field(default_factory=lambda: np.zeros(2))

    def update(self, dt_s: float, e: np.ndarray, e_rate: np.ndarray, integrate: bool = True) -> np.ndarray:
        """``integrate`` False = conditional integration: an axis then only integrates if that
        *unwinds* its integral (error of opposite sign), so a seeded or stale integral never sticks."""
        # Scalar math per axis (the same operations as the vector form): this runs every control step.
        e0, e1, d0, d1 = float(e[0]), float(e[1]), float(e_rate[0]), float(e_rate[1])
        if not (math.isfinite(e0) and math.isfinite(e1) and math.isfinite(d0) and math.isfinite(d1)):
            return self.k_i * self.integral.copy()  # keep the wind estimate, drop the bad sample
        i0, i1 = float(self.integral[0]), float(self.integral[1])
        if dt_s > 0.0:
            if integrate or e0 * i0 < 0.0:
                i0 = i0 + e0 * dt_s
            if integrate or e1 * i1 < 0.0:
                i1 = i1 + e1 * dt_s
            if self.k_i <= 0.0:
                i0 = i1 = 0.0
            else:
                m = self.integrator_limit / self.k_i
                i0, i1 = min(max(i0, -m), m), min(max(i1, -m), m)
            self.integral = np.array([i0, i1])
        return np.array([self.k_p * e0 + self.k_d * d0 + self.k_i * i0, self.k_p * e1 + self.k_d * d1 + self.k_i * i1])

    def _clamp(self, i: np.ndarray) -> np.ndarray:
        if self.k_i <= 0.0:
            return np.zeros(2)
        m = self.integrator_limit / self.k_i
        return np.clip(i, -m, m)

    def set_integral(self, i: np.ndarray) -> None:
        self.integral = self._clamp(np.asarray(i, dtype=float)[:2].copy())

    def integral_effort(self) -> np.ndarray:
        return self.k_i * self.integral
