"""Relative tracking (3.16)-(3.18) and the descent logic of thesis 3.4 "Descent".

Feedback acts on the relative estimate in Q0 and is NOT rotated (3.18): no
GPS or magnetometer error enters the loop.  The feed-forward is the drag
balance (3.3) at the target's estimated velocity, rotated by R̄_psi.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from estimation.relative import RelativeState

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
    #: low-passed relative velocity and target acceleration (``derivative_lpf_tau_s``), None = unseeded
    _v_f: tuple[float, float] | None = field(init=False, default=None)
    _a_f: tuple[float, float] | None = field(init=False, default=None)

    def __post_init__(self) -> None:
        p = self.params
        self.pid = Pid2(p.k_r_p, p.k_r_i, p.k_r_d, p.integrator_limit_mps2)

    def reset_filters(self) -> None:
        """Forget the low-passed velocity / acceleration (a new relative stretch starts from its own)."""
        self._v_f = self._a_f = None

    def _lpf(self, prev: tuple[float, float] | None, x: np.ndarray, dt_s: float) -> tuple[float, float]:
        """First-order low-pass (time constant ``derivative_lpf_tau_s``), seeded by the first sample."""
        x0, x1 = float(x[0]), float(x[1])
        tau = self.params.derivative_lpf_tau_s
        if not (math.isfinite(x0) and math.isfinite(x1)):
            return prev if prev is not None else (x0, x1)  # a bad sample is not stored (the PID drops it)
        if prev is None or tau <= 0.0 or not (math.isfinite(prev[0]) and math.isfinite(prev[1])):
            return (x0, x1)
        k = dt_s / (tau + dt_s) if dt_s > 0.0 else 0.0
        return (prev[0] + k * (x0 - prev[0]), prev[1] + k * (x1 - prev[1]))

    def update(
        self, dt_s: float, p_rel_q0: np.ndarray, v_rel_q0: np.ndarray, v_s_e: np.ndarray | None, psi_rad: float,
        wind_e: np.ndarray | None = None, a_target_q0: np.ndarray | None = None,
    ) -> np.ndarray:
        """(3.16)-(3.18): desired Q0 acceleration.  ``p_rel_q0`` is P_r (pad minus vehicle).

        ``a_target_q0``: the target's estimated acceleration in Q0; ``accel_feedforward`` of it is
        added (to ride with a braking / turning target the vehicle needs the same acceleration; the
        PID would only find it through an error).
        """
        # Conditional integration (anti-windup): the integrators are there for the wind, not to
        # remember the metres of error at hand-over (which would make the vehicle circle the pad).
        near = math.hypot(float(p_rel_q0[0]), float(p_rel_q0[1])) < self.params.integrate_below_m
        # The derivative acts on a low-passed relative velocity (issue 12): K_r,d 3.2 on the raw estimate
        # turned its 1-5 Hz noise into 8-16 deg of tilt chatter in DESCENT.
        self._v_f = self._lpf(self._v_f, v_rel_q0, dt_s)
        u_fb = self.pid.update(dt_s, p_rel_q0, np.array(self._v_f), integrate=near)  # (3.16)-(3.17), not rotated
        k_a = self.params.accel_feedforward
        if k_a > 0.0 and a_target_q0 is not None:
            self._a_f = self._lpf(self._a_f, a_target_q0, dt_s)
            u_fb = np.array([float(u_fb[0]) + k_a * self._a_f[0], float(u_fb[1]) + k_a * self._a_f[1]])
        if v_s_e is None:
            return u_fb
        ax, ay = float(v_s_e[0]), float(v_s_e[1])
        if wind_e is not None:
            ax, ay = ax - float(wind_e[0]), ay - float(wind_e[1])
        u_f = tilted_drag_feedforward((ax, ay), self.drag_coeff_e, self.mass_kg)
        fx, fy = rot2_apply(psi_rad, float(u_f[0]), float(u_f[1]))
        return np.array([float(u_fb[0]) + fx, float(u_fb[1]) + fy])  # (3.18)


def predicted_contact_error_m(rel: RelativeState, p_ref_q0: np.ndarray, height_m: float, params: TrackingParams) -> float:
    """The horizontal error the relative state predicts at contact (the 'contact' descent gate).

    e_c = |e + V_r T + a T^2 / 2| + k sigma, with e = P_r - reference (the error the loop regulates),
    a the filter's acceleration state (the target's manoeuvre; 0 in a CV filter is fine), T the time
    to contact min((h - h_td) / v_final, contact_horizon_s) and sigma the larger horizontal position
    std of the estimate.  A vehicle still closing on the pad, or a pad still accelerating away, predicts
    an error at contact that the current error alone does not show.
    """
    p = params
    T = min(max(height_m - p.touchdown_height_m, 0.0) / p.final_descent_rate_mps, p.contact_horizon_s)
    e = np.asarray(p_ref_q0, dtype=float)[:2]
    v = rel.v_rel_q0_mps[:2]
    a = rel.accel_bias_q0_mps2[:2]
    pred = e + v * T + 0.5 * a * T * T
    sig = float(np.max(rel.pos_sigma_m[:2]))
    return float(math.hypot(float(pred[0]), float(pred[1]))) + p.contact_sigma_k * sig


@dataclass
class DescentRamp:
    """Height command ramp: -rate while |error| < threshold, frozen above it (thesis 3.4 "Descent")."""

    params: TrackingParams
    z_cmd_m: float = 10.0
    frozen: bool = False
    frozen_s: float = 0.0  # time frozen since the last descending step (for the patience rule)

    def threshold(self, height_m: float | None) -> float:
        """Error threshold for descending: tighter near the pad (no touchdown while off-centre),
        relaxed the longer the descent has been frozen when ``descent_patience_s`` > 0 (the 'error'
        gate only: the 'contact' gate compares the predicted error at contact with contact_error_m
        below low_height_m and is never relaxed)."""
        p = self.params
        thr = p.descent_error_m
        low = height_m is not None and height_m < p.low_height_m
        if p.descent_gate == "contact":
            return min(p.descent_error_m, p.contact_error_m) if low else thr
        if low:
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
