"""Relative tracking (3.16)-(3.18) and the descent logic of thesis 3.4 "Descent".

Feedback acts on the relative estimate in Q0 and is NOT rotated (3.18): no
GPS or magnetometer error enters the loop.  The feed-forward is the drag
balance (3.3) at the target's estimated velocity, rotated by R̄_psi.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from guidance.inversion import rot2_apply, tilted_drag_feedforward
from guidance.params import TrackingParams
from guidance.pid import Pid2


@dataclass
class TrackingController:
    params: TrackingParams
    mass_kg: float
    drag_coeff_e: np.ndarray
    pid: Pid2 = field(init=False)

    def __post_init__(self) -> None:
        p = self.params
        self.pid = Pid2(p.k_r_p, p.k_r_i, p.k_r_d, p.integrator_limit_mps2)

    def update(
        self, dt_s: float, p_rel_q0: np.ndarray, v_rel_q0: np.ndarray, v_s_e: np.ndarray | None, psi_rad: float,
        wind_e: np.ndarray | None = None,
    ) -> np.ndarray:
        """(3.16)-(3.18): desired Q0 acceleration.  ``p_rel_q0`` is P_r (pad minus vehicle)."""
        # Conditional integration (anti-windup): the integrators are there for the wind, not to
        # remember the metres of error at hand-over (which would make the vehicle circle the pad).
        near = math.hypot(float(p_rel_q0[0]), float(p_rel_q0[1])) < self.params.integrate_below_m
        u_fb = self.pid.update(dt_s, p_rel_q0, v_rel_q0, integrate=near)  # (3.16)-(3.17), not rotated
        if v_s_e is None:
            return u_fb
        ax, ay = float(v_s_e[0]), float(v_s_e[1])
        if wind_e is not None:
            ax, ay = ax - float(wind_e[0]), ay - float(wind_e[1])
        u_f = tilted_drag_feedforward((ax, ay), self.drag_coeff_e, self.mass_kg)
        fx, fy = rot2_apply(psi_rad, float(u_f[0]), float(u_f[1]))
        return np.array([float(u_fb[0]) + fx, float(u_fb[1]) + fy])  # (3.18)


@dataclass
class DescentRamp:
    """Height command ramp: -rate while |error| < threshold, frozen above it (thesis 3.4 "Descent")."""

    params: TrackingParams
    z_cmd_m: float = 10.0
    frozen: bool = False
    frozen_s: float = 0.0  # time frozen since the last descending step (for the patience rule)

    def threshold(self, height_m: float | None) -> float:
        """Error threshold for descending: tighter near the pad (no touchdown while off-centre),
        relaxed the longer the descent has been frozen when ``descent_patience_s`` > 0."""
        p = self.params
        thr = p.descent_error_m
        if height_m is not None and height_m < p.low_height_m:
            thr = min(p.descent_error_m, p.descent_error_low_m)
        if p.descent_patience_s > 0.0:
            thr *= 1.0 + self.frozen_s / p.descent_patience_s
        return thr

    def update(self, dt_s: float, horiz_err_m: float, rate_mps: float | None = None, height_m: float | None = None) -> float:
        rate = self.params.descent_rate_mps if rate_mps is None else rate_mps
        self.frozen = not (horiz_err_m < self.threshold(height_m))
        if not self.frozen:
            self.z_cmd_m -= rate * dt_s
            self.frozen_s = max(0.0, self.frozen_s - 2.0 * dt_s)
        else:
            self.frozen_s += dt_s
        return self.z_cmd_m
