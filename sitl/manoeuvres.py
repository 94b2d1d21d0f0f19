"""Manoeuvring target paths: what cars and boats do, exact in time (issue 11).

The planar motions of ``sitl.target`` beyond straight lines and arcs.  Each is
a function of time alone (built once from the config, and for ``random`` from a
seeded generator), so the pad pose at any past capture instant is exact, as
for the closed-form motions:

* ``weave``: straight along ``heading_deg`` at ``speed_mps`` plus a lateral
  sinusoid y_l = A sin(2 pi t / T) (``weave_amp_m``, ``weave_period_s``); peak
  lateral acceleration A (2 pi / T)^2.  The deck heads along the velocity.
* ``accel_brake``: straight; the speed cycles between ``speed_mps`` and
  ``speed2_mps`` at +-``accel_mps2``, each speed held ``hold_s``, the first
  change at ``manoeuvre_t_s``.
* ``stop_and_go``: the same cycle down to a stand (speed 0) held ``stop_s``.
* ``zigzag``: constant ``speed_mps``; from ``manoeuvre_t_s`` the heading steps
  between ``heading_deg`` +- ``zigzag_deg`` every ``zigzag_period_s``, turning at
  ``turn_rate_dps`` (a constant-rate arc) between the legs.
* ``random``: a seeded random manoeuvre: a horizontal Ornstein-Uhlenbeck
  acceleration (std ``random_accel_sigma_mps2``, correlation time
  ``random_accel_tau_s``) plus a pull of the velocity back to ``speed_mps``
  along ``heading_deg`` (time constant ``random_speed_tau_s``, so the target
  neither stops nor runs away), sampled every ``RANDOM_DT_S`` and held
  (piecewise-constant acceleration: exact kinematics in between).

Paths are tabulated up to ``horizon_s``; after it the target goes straight on
at its last velocity.  Speed segments are straight lines of constant
acceleration, turns arcs of constant speed, so each piece is closed form.

API::

    path = planar_path(cfg, rng)     # None for the motions sitl.target handles itself
    x, y, psi, vx, vy = path(t)
    ax, ay = path.accel(t)           # for tests and scoring (exact, not differenced)
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

#: Sample period of the random manoeuvre's acceleration (s).
RANDOM_DT_S = 0.02

MANOEUVRES = ("weave", "accel_brake", "stop_and_go", "zigzag", "random")


class PlanarPath(Protocol):
    def __call__(self, t: float) -> tuple[float, float, float, float, float]: ...

    def accel(self, t: float) -> tuple[float, float]: ...


@dataclass(frozen=True)
class _Piece:
    """Constant along-track acceleration ``a`` (turn rate 0) or constant turn rate ``w`` (a = 0) from t0."""

    t0: float
    x0: float
    y0: float
    psi0: float
    v0: float
    a: float
    w: float

    def at(self, t: float) -> tuple[float, float, float, float, float]:
        dt = t - self.t0
        if self.w == 0.0:
            s = self.v0 * dt + 0.5 * self.a * dt * dt
            v = self.v0 + self.a * dt
            c, sn = math.cos(self.psi0), math.sin(self.psi0)
            return self.x0 + s * c, self.y0 + s * sn, self.psi0, v * c, v * sn
        psi = self.psi0 + self.w * dt
        r = self.v0 / self.w
        x = self.x0 + r * (math.sin(psi) - math.sin(self.psi0))
        y = self.y0 - r * (math.cos(psi) - math.cos(self.psi0))
        return x, y, psi, self.v0 * math.cos(psi), self.v0 * math.sin(psi)

    def accel(self, t: float) -> tuple[float, float]:
        _, _, psi, vx, vy = self.at(t)
        if self.w == 0.0:
            return self.a * math.cos(psi), self.a * math.sin(psi)
        return -self.w * vy, self.w * vx  # centripetal: w x v


class PiecewisePath:
    """A chain of :class:`_Piece` s, each starting where the last ended (continuous pose and velocity)."""

    def __init__(self, x0: float, y0: float, psi0: float, v0: float, plan: list[tuple[float, float, float]]) -> None:
        """``plan``: (duration_s, accel_mps2, turn_rate_radps) per piece, in order; the last is open-ended."""
        pieces: list[_Piece] = []
        t, x, y, psi, v = 0.0, x0, y0, psi0, v0
        for dur, a, w in plan:
            p = _Piece(t, x, y, psi, v, float(a), float(w))
            pieces.append(p)
            t += dur
            x, y, psi, vx, vy = p.at(t)
            v = math.hypot(vx, vy) if p.a == 0.0 else max(0.0, p.v0 + p.a * dur)  # exact at a stand, never < 0
        pieces.append(_Piece(t, x, y, psi, v, 0.0, 0.0))
        self._pieces = pieces
        self._t0s = [p.t0 for p in pieces]

    def _piece(self, t: float) -> _Piece:
        return self._pieces[max(0, bisect.bisect_right(self._t0s, t) - 1)]

    def __call__(self, t: float) -> tuple[float, float, float, float, float]:
        return self._piece(t).at(t)

    def accel(self, t: float) -> tuple[float, float]:
        return self._piece(t).accel(t)


class WeavePath:
    """Straight at v along psi0 plus a lateral sinusoid A sin(omega t); heading along the velocity."""

    def __init__(self, x0: float, y0: float, psi0: float, v: float, amp_m: float, period_s: float) -> None:
        self.x0, self.y0, self.psi0, self.v = x0, y0, psi0, v
        self.A, self.om = amp_m, 2.0 * math.pi / period_s
        self.c, self.s = math.cos(psi0), math.sin(psi0)

    def __call__(self, t: float) -> tuple[float, float, float, float, float]:
        lat = self.A * math.sin(self.om * t)
        dlat = self.A * self.om * math.cos(self.om * t)
        along = self.v * t
        x = self.x0 + along * self.c - lat * self.s
        y = self.y0 + along * self.s + lat * self.c
        vx = self.v * self.c - dlat * self.s
        vy = self.v * self.s + dlat * self.c
        psi = self.psi0 + math.atan2(dlat, self.v) if self.v > 1e-6 else self.psi0
        return x, y, psi, vx, vy

    def accel(self, t: float) -> tuple[float, float]:
        ddlat = -self.A * self.om * self.om * math.sin(self.om * t)
        return -ddlat * self.s, ddlat * self.c


class RandomPath:
    """Piecewise-constant 2-D acceleration on a fixed grid (see module docstring), tabulated once."""

    def __init__(self, x0: float, y0: float, psi0: float, v: float, sigma: float, tau_s: float,
                 speed_tau_s: float, horizon_s: float, rng: np.random.Generator) -> None:
        n = int(math.ceil(horizon_s / RANDOM_DT_S))
        h = RANDOM_DT_S
        v_nom = np.array([v * math.cos(psi0), v * math.sin(psi0)])
        # OU acceleration, exact discretisation: a_{k+1} = phi a_k + sigma sqrt(1 - phi^2) n_k
        phi = math.exp(-h / tau_s)
        kick = sigma * math.sqrt(1.0 - phi * phi)
        noise = rng.standard_normal((n, 2))
        ou = np.zeros(2)
        acc = np.zeros((n, 2))
        pos = np.zeros((n + 1, 2))
        vel = np.zeros((n + 1, 2))
        pos[0] = (x0, y0)
        vel[0] = v_nom
        for k in range(n):
            ou = phi * ou + kick * noise[k]  # the first sample is drawn too: no deterministic start
            a = ou - (vel[k] - v_nom) / speed_tau_s
            acc[k] = a
            vel[k + 1] = vel[k] + a * h
            pos[k + 1] = pos[k] + vel[k] * h + 0.5 * a * h * h
        self._acc, self._pos, self._vel, self._n = acc, pos, vel, n
        self._psi0 = psi0

    def _k(self, t: float) -> tuple[int, float]:
        k = int(t / RANDOM_DT_S)
        if k >= self._n:
            return self._n, t - self._n * RANDOM_DT_S
        return k, t - k * RANDOM_DT_S

    def __call__(self, t: float) -> tuple[float, float, float, float, float]:
        k, d = self._k(max(t, 0.0))
        a = self._acc[k] if k < self._n else (0.0, 0.0)
        p, v = self._pos[k], self._vel[k]
        x = float(p[0] + v[0] * d + 0.5 * a[0] * d * d)
        y = float(p[1] + v[1] * d + 0.5 * a[1] * d * d)
        vx, vy = float(v[0] + a[0] * d), float(v[1] + a[1] * d)
        psi = math.atan2(vy, vx) if math.hypot(vx, vy) > 0.05 else self._psi0
        return x, y, psi, vx, vy

    def accel(self, t: float) -> tuple[float, float]:
        k, _ = self._k(max(t, 0.0))
        if k >= self._n:
            return 0.0, 0.0
        return float(self._acc[k][0]), float(self._acc[k][1])


def _speed_cycle(v_hi: float, v_lo: float, accel: float, t_first: float, hold_hi: float, hold_lo: float,
                 horizon_s: float) -> list[tuple[float, float, float]]:
    """Cruise at v_hi until t_first, then ramp to v_lo, hold, ramp back, hold, ... up to the horizon."""
    plan: list[tuple[float, float, float]] = [(t_first, 0.0, 0.0)]
    t = t_first
    ramp = abs(v_hi - v_lo) / accel
    sign = -1.0 if v_lo < v_hi else 1.0
    while t < horizon_s:
        plan += [(ramp, sign * accel, 0.0), (hold_lo, 0.0, 0.0), (ramp, -sign * accel, 0.0), (hold_hi, 0.0, 0.0)]
        t += 2.0 * ramp + hold_lo + hold_hi
    return plan


def _zigzag(zig_rad: float, w: float, t_first: float, period_s: float, horizon_s: float) -> list[tuple[float, float, float]]:
    """Straight until t_first; then turn to +zig, hold, turn to -zig, ... one heading step per period."""
    plan: list[tuple[float, float, float]] = [(t_first, 0.0, 0.0)]
    turn1 = zig_rad / w
    plan += [(turn1, 0.0, w), (max(period_s - turn1, 0.0), 0.0, 0.0)]
    t, sign = t_first + period_s, -1.0
    turn2 = 2.0 * zig_rad / w
    while t < horizon_s:
        plan += [(turn2, 0.0, sign * w), (max(period_s - turn2, 0.0), 0.0, 0.0)]
        t += max(period_s, turn2)
        sign = -sign
    return plan


def planar_path(cfg, rng: np.random.Generator | None = None) -> PlanarPath | None:
    """The path of a manoeuvre motion (``cfg``: sitl.scenario.TargetConfig), or None for the others."""
    m = cfg.motion
    if m not in MANOEUVRES:
        return None
    x0, y0 = float(cfg.p0_e_m[0]), float(cfg.p0_e_m[1])
    psi0 = math.radians(cfg.heading_deg)
    v = float(cfg.speed_mps)
    H = float(cfg.horizon_s)
    if m == "weave":
        return WeavePath(x0, y0, psi0, v, cfg.weave_amp_m, cfg.weave_period_s)
    if m == "accel_brake":
        plan = _speed_cycle(v, cfg.speed2_mps, cfg.accel_mps2, cfg.manoeuvre_t_s, cfg.hold_s, cfg.hold_s, H)
        return PiecewisePath(x0, y0, psi0, v, plan)
    if m == "stop_and_go":
        plan = _speed_cycle(v, 0.0, cfg.accel_mps2, cfg.manoeuvre_t_s, cfg.hold_s, cfg.stop_s, H)
        return PiecewisePath(x0, y0, psi0, v, plan)
    if m == "zigzag":
        w = math.radians(cfg.turn_rate_dps)
        if cfg.zigzag_deg <= 0.0:
            return PiecewisePath(x0, y0, psi0, v, [])
        plan = _zigzag(math.radians(cfg.zigzag_deg), abs(w), cfg.manoeuvre_t_s, cfg.zigzag_period_s, H)
        return PiecewisePath(x0, y0, psi0, v, plan)
    if rng is None:
        raise ValueError("target.motion 'random' needs a seeded generator (sitl.world passes one)")
    return RandomPath(x0, y0, psi0, v, cfg.random_accel_sigma_mps2, cfg.random_accel_tau_s,
                      cfg.random_speed_tau_s, H, rng)
