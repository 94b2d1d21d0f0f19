"""Rendezvous (thesis 3.2): intercept point (3.4)-(3.6) and the along/cross-track PID (3.7)-(3.10).

Geometry.  Quadrotor at ``p_q`` (2-D, E), target at ``p_s`` moving at constant
``v_s``; the quadrotor flies at the programmed speed ``v_m``.  In the triangle
(quadrotor, target, rendezvous point) the angle at the target is ``beta``,
between the target's velocity and the vector from the target to the
quadrotor; the law of sines gives the angle ``lambda`` between the line of
sight and the quadrotor's heading (3.4).  The heading is the line of sight
turned by +/- lambda (and, when v_s > v_m, +/- (pi - lambda)); each candidate
heading is pushed through (3.6) to a time t_r, and the smallest positive
time whose two sides of (3.6) agree is kept.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from guidance.inversion import tilted_drag_feedforward, rot2
from guidance.params import RendezvousParams


@dataclass(frozen=True)
class RendezvousSolution:
    """An intercept course: heading xi (ENU, from east, CCW), time, point; or pursuit."""

    feasible: bool
    heading_rad: float
    t_r_s: float  # time to rendezvous (inf when pursuing without an intercept)
    p_d_e_m: np.ndarray  # (2,) rendezvous point P_d (pursuit: the target's current position)
    v_m_e_mps: np.ndarray  # (2,) desired quadrotor velocity (3.5)
    reason: str = ""


def solve_rendezvous(p_q_e: np.ndarray, p_s_e: np.ndarray, v_s_e: np.ndarray, v_m: float) -> RendezvousSolution:
    """(3.4)-(3.6): both headings, keep the smallest positive time.

    When no intercept exists (``v_m <= |v_s|`` and the target runs away) the
    answer is a pursuit course at ``v_m`` towards the target, flagged
    ``feasible=False`` with the reason.
    """
    p_q = np.asarray(p_q_e, dtype=float)[:2]
    p_s = np.asarray(p_s_e, dtype=float)[:2]
    v_s = np.asarray(v_s_e, dtype=float)[:2]
    d = p_s - p_q
    dist = float(np.hypot(*d))
    speed_s = float(np.hypot(*v_s))
    los = math.atan2(d[1], d[0])
    if dist < 1e-6:
        v = v_m * (v_s / speed_s) if speed_s > 1e-9 else np.zeros(2)
        h = math.atan2(v_s[1], v_s[0]) if speed_s > 1e-9 else 0.0
        return RendezvousSolution(True, h, 0.0, p_q.copy(), v, "at the target")
    if speed_s < 1e-9:
        return RendezvousSolution(True, los, dist / v_m, p_s.copy(), v_m * d / dist, "target stationary")

    # beta = angle at the target between v_s and (p_q - p_s)  [thesis beta = |alpha - gamma|]
    alpha = math.atan2(v_s[1], v_s[0])
    gamma = math.atan2(-d[1], -d[0])
    beta = abs(_wrap(alpha - gamma))
    s = speed_s * math.sin(beta) / v_m  # (3.4)
    candidates: list[tuple[float, float]] = []
    if s <= 1.0 + 1e-12:
        lam = math.asin(min(1.0, s))
        for ang in {lam, math.pi - lam}:
            for sign in (1.0, -1.0):
                xi = los + sign * ang
                t = _time_on_heading(d, v_s, v_m, xi)
                if t is not None:
                    candidates.append((t, xi))
    if not candidates:
        why = (
            f"no intercept: v_m {v_m:.1f} m/s <= target speed {speed_s:.1f} m/s, pursuing"
            if v_m <= speed_s
            else "no intercept, pursuing"
        )
        return RendezvousSolution(False, los, math.inf, p_s.copy(), v_m * d / dist, why)
    t_r, xi = min(candidates)
    v_m_vec = v_m * np.array([math.cos(xi), math.sin(xi)])  # (3.5) in ENU heading form
    p_d = p_s + t_r * v_s  # (3.6)
    reason = "intercept"
    if v_m <= speed_s:
        reason = f"intercept while v_m {v_m:.1f} m/s <= target speed {speed_s:.1f} m/s (target approaching)"
    return RendezvousSolution(True, xi, t_r, p_d, v_m_vec, reason)


def _time_on_heading(d: np.ndarray, v_s: np.ndarray, v_m: float, xi: float) -> float | None:
    """t such that p_s + t v_s == p_q + t v_m h(xi)  (3.6), or None if inconsistent / not positive."""
    w = v_m * np.array([math.cos(xi), math.sin(xi)]) - v_s  # closing velocity
    ww = float(w @ w)
    if ww < 1e-12:
        return None
    t = float(d @ w) / ww
    if t <= 0.0:
        return None
    resid = float(np.hypot(*(t * w - d)))
    if resid > 1e-6 * max(1.0, float(np.hypot(*d))):
        return None  # the extraneous heading: the two sides of (3.6) disagree
    return t


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


@dataclass
class RendezvousController:
    """Along-track speed / cross-track position PID (3.7)-(3.10) on one rendezvous course.

    State: the course (P_0, xi, v_m), the along-track velocity-error integral
    and the cross-track error integral.  ``update`` returns the desired
    acceleration in E (2-D); the caller rotates it into Q0 (3.10) and inverts it.
    """

    params: RendezvousParams
    mass_kg: float
    drag_coeff_e: np.ndarray
    solution: RendezvousSolution | None = None
    p0_e: np.ndarray | None = None
    t_solved_s: float = -math.inf
    i_at: float = 0.0
    i_ct: float = 0.0
    last_e_at_rate: float = 0.0
    last_e_ct: float = 0.0
    #: The approach speed actually flown: ``params.v_m_mps`` unless the lander adapts it to a fast
    #: target (guidance/envelope.adapted_v_m); the along-track law (3.8) then regulates this speed.
    v_m_mps: float | None = None

    @property
    def v_m(self) -> float:
        return self.params.v_m_mps if self.v_m_mps is None else self.v_m_mps

    def maybe_resolve(self, t_s: float, p_q_e: np.ndarray, p_s_e: np.ndarray, v_s_e: np.ndarray) -> bool:
        """Recompute every ``recompute_period_s``; adopt only if the point moved > ``recompute_min_shift_m``.

        Returns True when a new course was adopted.
        """
        if self.solution is not None and t_s - self.t_solved_s < self.params.recompute_period_s:
            return False
        new = solve_rendezvous(p_q_e, p_s_e, v_s_e, self.v_m)
        self.t_solved_s = t_s
        if self.solution is not None and new.feasible and self.solution.feasible:
            # Predict where the old point is now against the new one (both are fixed points in E).
            shift = float(np.hypot(*(new.p_d_e_m - self.solution.p_d_e_m)))
            if shift <= self.params.recompute_min_shift_m:
                return False
        self.adopt(new, p_q_e)
        return True

    def adopt(self, sol: RendezvousSolution, p_q_e: np.ndarray) -> None:
        """Fly a new course from here (P_0 = current position)."""
        if self.solution is not None:
            # Keep the integrators' effect in E when the heading changes (wind does not turn with us).
            acc_e = self.integrator_accel_e()
            self.solution = sol
            self.seed_from_accel_e(acc_e)
        else:
            self.solution = sol
        self.p0_e = np.asarray(p_q_e, dtype=float)[:2].copy()

    def time_to_go(self, t_s: float, p_q_e: np.ndarray, v_q_e: np.ndarray) -> float:
        if self.solution is None or not self.solution.feasible:
            return math.inf
        d = self.solution.p_d_e_m - np.asarray(p_q_e, dtype=float)[:2]
        along = float(d @ self._h())
        return max(0.0, along) / max(self.v_m, 1e-6)

    def _h(self) -> np.ndarray:
        xi = self.solution.heading_rad if self.solution else 0.0
        return np.array([math.cos(xi), math.sin(xi)])

    def _n(self) -> np.ndarray:
        xi = self.solution.heading_rad if self.solution else 0.0
        return np.array([-math.sin(xi), math.cos(xi)])

    def errors(self, p_q_e: np.ndarray, v_q_e: np.ndarray) -> tuple[float, float, float]:
        """(3.7): along-track speed error, cross-track error, cross-track error rate."""
        p = np.asarray(p_q_e, dtype=float)[:2]
        v = np.asarray(v_q_e, dtype=float)[:2]
        h, n = self._h(), self._n()
        e_at_rate = self.v_m - float(v @ h)  # desired along-track speed minus actual
        e_ct = -float((p - self.p0_e) @ n)  # desired: on the line P0 -> P_d
        e_ct_rate = -float(v @ n)
        return e_at_rate, e_ct, e_ct_rate

    def update(self, dt_s: float, p_q_e: np.ndarray, v_q_e: np.ndarray, wind_e: np.ndarray | None = None) -> np.ndarray:
        """(3.8)-(3.10) up to the rotation by psi: desired horizontal acceleration in E."""
        if self.solution is None:
            return np.zeros(2)
        pr = self.params
        e_at_rate, e_ct, e_ct_rate = self.errors(p_q_e, v_q_e)
        self.last_e_at_rate, self.last_e_ct = e_at_rate, e_ct
        if abs(e_at_rate) < pr.integrate_below_mps:  # no wind-up while accelerating to v_m
            self.i_at = _clamp_int(self.i_at + e_at_rate * dt_s, pr.k_at_i, pr.integrator_limit_mps2)
        self.i_ct = _clamp_int(self.i_ct + e_ct * dt_s, pr.k_ct_i, pr.integrator_limit_mps2)
        u_at = pr.k_at_d * e_at_rate + pr.k_at_i * self.i_at  # (3.8)
        u_ct = pr.k_ct_p * e_ct + pr.k_ct_d * e_ct_rate + pr.k_ct_i * self.i_ct  # (3.9)
        v_air = self.solution.v_m_e_mps if wind_e is None else self.solution.v_m_e_mps - np.asarray(wind_e, dtype=float)[:2]
        u_f = tilted_drag_feedforward(v_air, self.drag_coeff_e, self.mass_kg)  # (3.3), airspeed when the wind is known
        return u_at * self._h() + u_ct * self._n() + u_f  # (3.10) before R̄_psi

    def integrator_accel_e(self) -> np.ndarray:
        """The integrators' contribution K_i * I as an E-frame acceleration (for switching, 3.19)."""
        return self.params.k_at_i * self.i_at * self._h() + self.params.k_ct_i * self.i_ct * self._n()

    def seed_from_accel_e(self, acc_e: np.ndarray) -> None:
        acc = np.asarray(acc_e, dtype=float)
        self.i_at = float(acc @ self._h()) / self.params.k_at_i if self.params.k_at_i > 0 else 0.0
        self.i_ct = float(acc @ self._n()) / self.params.k_ct_i if self.params.k_ct_i > 0 else 0.0


def _clamp_int(i: float, k_i: float, limit: float) -> float:
    """Anti-windup: bound the integral so that |K_i * I| <= limit."""
    if k_i <= 0.0:
        return 0.0
    m = limit / k_i
    return max(-m, min(m, i))


__all__ = ["RendezvousSolution", "solve_rendezvous", "RendezvousController", "rot2"]
