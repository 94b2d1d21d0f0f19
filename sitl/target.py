"""The target vehicle that carries the landing pad: scripted motions, analytic in time.

Motions (TargetConfig.motion):

* ``stationary``: stays at ``p0_e_m``;
* ``straight``: constant velocity along ``heading_deg`` at ``speed_mps``;
* ``arc``: constant speed and turn rate (the thesis simulation, 4.3.1);
* ``arc_then_straight``: arc for ``arc_duration_s`` then straight on along the
  final heading (the thesis's indoor UGV test, 4.3.3);
* ``ship``: straight, plus heave, roll and pitch sinusoids of the deck;
* ``weave``, ``accel_brake``, ``stop_and_go``, ``zigzag``, ``random``: what cars
  and boats do (``sitl/manoeuvres.py``); ``random`` is tabulated from a seeded
  generator, exactly reproducible for a seed.

Because every motion is a closed-form (or tabulated, piecewise closed-form) function of time, the pad pose at any
past instant is exact (the camera renderer asks for capture times in the past).
The pad frame M is the deck frame: x forward (along heading), y left, z up; the
pad centre is ``deck_height_m`` above the target's reference point along M's z,
so the deck rolls and pitches about the reference point (a ship's waterline).

API::

    TargetMotion(cfg, rng=None).state(t) -> TargetState(p_ref_e_m, v_e_mps, yaw_rad, roll_rad, pitch_rad,
                                              pad_p_e_m, pad_v_e_mps, R_e_m (3x3 ndarray))
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from sitl.manoeuvres import planar_path
from sitl.scenario import TargetConfig


@dataclass(frozen=True, eq=False)
class TargetState:
    t_s: float
    p_ref_e_m: np.ndarray  # (3,) the target's reference point (waterline / ground contact)
    v_e_mps: np.ndarray  # (3,) its velocity
    yaw_rad: float  # ENU heading of the deck's x axis
    roll_rad: float
    pitch_rad: float
    pad_p_e_m: np.ndarray  # (3,) pad centre
    pad_v_e_mps: np.ndarray  # (3,) pad centre velocity (includes heave / roll / pitch rates)
    R_e_m: np.ndarray  # (3, 3) rotates pad-frame vectors into E
    q_e_m_wxyz: np.ndarray  # (4,) the same rotation as a unit quaternion (w, x, y, z)


def _quat_zyx(yaw: float, pitch: float, roll: float) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of Rz(yaw) Ry(pitch) Rx(roll)."""
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    return np.array([
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    ])


def _rot_zyx_rows(yaw: float, pitch: float, roll: float) -> tuple[float, ...]:
    """Rz(yaw) Ry(pitch) Rx(roll), row-major, as 9 floats."""
    cy, sy = math.cos(yaw), math.sin(yaw)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cr, sr = math.cos(roll), math.sin(roll)
    return (
        cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr,
        sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr,
        -sp, cp * sr, cp * cr,
    )


def _rot_zyx(yaw: float, pitch: float, roll: float) -> np.ndarray:
    return np.array(_rot_zyx_rows(yaw, pitch, roll)).reshape(3, 3)


class TargetMotion:
    """Closed-form pose of the target and its pad at any time t >= 0 (t < 0 is held at t = 0)."""

    def __init__(self, cfg: TargetConfig, rng: np.random.Generator | None = None) -> None:
        """``rng``: the seeded generator of the ``random`` manoeuvre (unused by the other motions)."""
        self.cfg = cfg
        self._path = planar_path(cfg, rng)
        self._p0 = np.array(cfg.p0_e_m, dtype=float)
        # the same numbers as plain floats: numpy scalar arithmetic is several times slower
        self._x0, self._y0, self._z0 = (float(c) for c in self._p0)
        self._psi0 = math.radians(cfg.heading_deg)
        self._w = math.radians(cfg.turn_rate_dps)
        self._v = cfg.speed_mps
        self._static: TargetState | None = None
        # the last state built: the World asks for the same instant several times per step (its
        # truth, the rangefinder ray, the target's GPS fix); states are immutable, so share it
        self._last: TargetState | None = None

    def _planar(self, t: float) -> tuple[float, float, float, float, float]:
        """x, y, heading, vx, vy of the reference point at time t."""
        c = self.cfg
        t = max(t, 0.0)
        x0, y0 = self._x0, self._y0
        psi0, v, w = self._psi0, self._v, self._w
        if c.motion == "stationary":
            return x0, y0, psi0, 0.0, 0.0
        if self._path is not None:
            return self._path(t)
        if c.motion in ("straight", "ship") or abs(w) < 1e-9:
            return x0 + v * t * math.cos(psi0), y0 + v * t * math.sin(psi0), psi0, v * math.cos(psi0), v * math.sin(psi0)
        t_arc = t if c.motion == "arc" else min(t, c.arc_duration_s)
        psi = psi0 + w * t_arc
        x = x0 + v / w * (math.sin(psi) - math.sin(psi0))
        y = y0 - v / w * (math.cos(psi) - math.cos(psi0))
        if c.motion == "arc_then_straight" and t > c.arc_duration_s:
            dt = t - c.arc_duration_s
            x += v * dt * math.cos(psi)
            y += v * dt * math.sin(psi)
        return x, y, psi, v * math.cos(psi), v * math.sin(psi)

    def planar_accel(self, t: float) -> tuple[float, float]:
        """Horizontal acceleration of the reference point in E (exact; for tests and scoring)."""
        t = max(t, 0.0)
        c = self.cfg
        if self._path is not None:
            return self._path.accel(t)
        if c.motion in ("stationary", "straight", "ship") or abs(self._w) < 1e-9:
            return 0.0, 0.0
        if c.motion == "arc_then_straight" and t > c.arc_duration_s:
            return 0.0, 0.0
        _, _, _, vx, vy = self._planar(t)
        return -self._w * vy, self._w * vx

    def _deck(self, t: float) -> tuple[float, float, float, float, float, float]:
        """heave, roll, pitch and their rates (ship only)."""
        c = self.cfg
        if c.motion != "ship":
            return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
        wh = 2.0 * math.pi / c.heave_period_s
        wr = 2.0 * math.pi / c.roll_period_s
        wp = 2.0 * math.pi / c.pitch_period_s
        ar, ap = math.radians(c.roll_amp_deg), math.radians(c.pitch_amp_deg)
        # phases offset so the three motions are not in lockstep
        return (
            c.heave_amp_m * math.sin(wh * t), ar * math.sin(wr * t + 1.0), ap * math.sin(wp * t + 2.0),
            c.heave_amp_m * wh * math.cos(wh * t), ar * wr * math.cos(wr * t + 1.0), ap * wp * math.cos(wp * t + 2.0),
        )

    def pad_position(self, t: float) -> tuple[float, float, float]:
        """Pad centre in E (fast path for contact checks)."""
        x, y, psi, _, _ = self._planar(t)
        h = self.cfg.deck_height_m
        if self.cfg.motion != "ship":
            return x, y, self._z0 + h
        heave, roll, pitch, *_ = self._deck(t)
        r = _rot_zyx_rows(psi, pitch, roll)
        return x + r[2] * h, y + r[5] * h, self._z0 + heave + r[8] * h

    def state(self, t: float) -> TargetState:
        if self._static is not None:
            return self._static if self._static.t_s == t else dataclasses.replace(self._static, t_s=float(t))
        last = self._last
        if last is not None and last.t_s == t:
            return last
        x, y, psi, vx, vy = self._planar(t)
        heave, roll, pitch, dheave, droll, dpitch = self._deck(t)
        r = _rot_zyx_rows(psi, pitch, roll)
        R = np.array(r).reshape(3, 3)
        z = self._z0 + heave
        h = self.cfg.deck_height_m
        p_ref = np.array((x, y, z))
        v_ref = np.array((vx, vy, dheave))
        # p_ref + R[:, 2] h, in floats (the same two roundings per axis as the array expression)
        pad = np.array((x + r[2] * h, y + r[5] * h, z + r[8] * h))
        if self.cfg.motion == "ship":
            # pad velocity by central difference of the closed form (adds the roll / pitch lever arm)
            e = 1e-4
            pa = np.array(self.pad_position(t + e))
            pb = np.array(self.pad_position(max(t - e, 0.0)))
            pad_v = (pa - pb) / (t + e - max(t - e, 0.0))
        else:
            pad_v = np.array((vx, vy, dheave))  # a level deck translates with the reference point
        st = TargetState(float(t), p_ref, v_ref, psi, roll, pitch, pad, pad_v, R, _quat_zyx(psi, pitch, roll))
        if self.cfg.motion == "stationary":
            self._static = st
        self._last = st
        return st
