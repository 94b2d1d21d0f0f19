"""A two-axis PID with a bounded integral: the building block of (3.12)-(3.13) and (3.16)-(3.17)."""

from __future__ import annotations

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
        e = np.asarray(e, dtype=float)[:2]
        de = np.asarray(e_rate, dtype=float)[:2]
        if not (np.all(np.isfinite(e)) and np.all(np.isfinite(de))):
            return self.k_i * self.integral.copy()  # keep the wind estimate, drop the bad sample
        if dt_s > 0.0:
            mask = np.ones(2, bool) if integrate else (e * self.integral < 0.0)
            self.integral = self._clamp(self.integral + np.where(mask, e * dt_s, 0.0))
        return self.k_p * e + self.k_d * de + self.k_i * self.integral

    def _clamp(self, i: np.ndarray) -> np.ndarray:
        if self.k_i <= 0.0:
            return np.zeros(2)
        m = self.integrator_limit / self.k_i
        return np.clip(i, -m, m)

    def set_integral(self, i: np.ndarray) -> None:
        self.integral = self._clamp(np.asarray(i, dtype=float)[:2].copy())

    def integral_effort(self) -> np.ndarray:
        return self.k_i * self.integral
