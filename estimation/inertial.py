"""Inertial-stage estimators (rendezvous and acquisition, thesis 3.2-3.3 and 4.3.1).

- ``TargetCvFilter``: the target's position and velocity in E from its own
  GPS reports with a constant-velocity Kalman filter (2.17; 4.3.1: "A Kalman
  filter with a constant velocity model is used to smooth the position and
  estimate a velocity for the target").  Reported velocity is fused when
  present.  A jump the model cannot explain (a GPS glitch) is gated out;
  if it persists for ``reinit_after_rejections`` reports the filter accepts
  the new position (re-initialises) rather than ignoring the target forever.
- ``VehicleInertialFilter``: vehicle position and velocity in E, propagated
  with the accelerometer ((R_Q^E f) - g, 2.19) and corrected by the
  autopilot's GPS-aided estimate (``VehicleNavSample``) and optionally the
  barometer on z.  It gives a smooth estimate at IMU rate between the
  autopilot's navigation reports.

Both fuse samples at their own timestamps with replay (``estimation.delayed``).

API summary
-----------
- ``TargetCvConfig``, ``TargetCvFilter(cfg)``: ``on_gps(sample) -> str``
  (status), ``predict(t_s) -> InertialState | None``, ``state``, ``n_rejected``.
- ``VehicleInertialConfig``, ``VehicleInertialFilter(cfg)``:
  ``propagate(t_s, a_e_mps2)``, ``on_nav(sample) -> str``, ``on_baro(sample) -> str``,
  ``predict(t_s)``, ``state``.
- ``accel_e_from_imu(R_e_q, accel_q) -> (3,)``.
- Pure: ``cv_step(x, P, dt, a_e, q)``, ``pos_vel_update(x, P, p, v, sigma_p, sigma_v, gate)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.spatial.transform import Rotation

from config.loader import param
from estimation import kalman
from estimation.delayed import DelayedFusion
from estimation.measurements import BaroSample, TargetGpsSample, VehicleNavSample

G_MPS2 = 9.80665


@dataclass(frozen=True)
class TargetCvConfig:
    q_accel_xy: float = param(0.3, min=1e-6, max=1e3, unit="m^2/s^3", doc="target manoeuvre noise density, horizontal")
    q_accel_z: float = param(0.1, min=1e-6, max=1e3, unit="m^2/s^3", doc="vertical (ship heave)")
    sigma_pos_m: float = param(1.0, min=1e-3, max=100.0, unit="m", doc="GPS position noise (white part)")
    sigma_vel_mps: float = param(0.3, min=1e-3, max=50.0, unit="m/s", doc="GPS velocity noise when reported")
    init_sigma_vel_mps: float = param(3.0, min=1e-3, max=100.0, unit="m/s")
    nis_gate: float = param(27.86, min=1.0, max=1e6, doc="chi-square gate (6 dof 99.99 %; 3-dof reports use 21.11)")
    nis_gate_3dof: float = param(21.11, min=1.0, max=1e6)
    reinit_after_rejections: int = param(10, min=1, max=10000)
    history_s: float = param(1.0, min=0.02, max=10.0, unit="s")


@dataclass(frozen=True)
class VehicleInertialConfig:
    q_accel: float = param(0.2, min=1e-6, max=1e3, unit="m^2/s^3", doc="accelerometer input noise density")
    sigma_pos_m: float = param(0.5, min=1e-3, max=100.0, unit="m", doc="autopilot position estimate noise")
    sigma_vel_mps: float = param(0.2, min=1e-3, max=50.0, unit="m/s")
    sigma_baro_m: float = param(0.5, min=1e-3, max=50.0, unit="m")
    init_sigma_vel_mps: float = param(1.0, min=1e-3, max=100.0, unit="m/s")
    nis_gate: float = param(27.86, min=1.0, max=1e6)
    reinit_after_rejections: int = param(10, min=1, max=10000)
    history_s: float = param(0.5, min=0.02, max=10.0, unit="s")


@dataclass(frozen=True, eq=False)
class InertialState:
    t_s: float
    p_e_m: np.ndarray
    v_e_mps: np.ndarray
    cov: np.ndarray


def accel_e_from_imu(R_e_q: Rotation, accel_q_mps2: np.ndarray) -> np.ndarray:
    """Vehicle acceleration in E from specific force: R_Q^E f - g z_E."""
    return R_e_q.apply(np.asarray(accel_q_mps2, dtype=float)) - np.array([0.0, 0.0, G_MPS2])


def cv_step(x: np.ndarray, P: np.ndarray, dt: float, a_e: np.ndarray | None,
            q: np.ndarray | tuple[float, float, float]) -> tuple[np.ndarray, np.ndarray]:
    """3-D constant-velocity prediction with an optional known acceleration input (q per axis, or one value)."""
    qk = q if isinstance(q, tuple) else tuple(float(c) for c in np.broadcast_to(q, (3,)))
    F, B, Q = _cv_model(float(dt), qk)
    if a_e is None:
        return kalman.predict(x, P, F, Q)
    return kalman.predict(x, P, F, Q, B, np.asarray(a_e, dtype=float))


@lru_cache(maxsize=512)
def _cv_model(dt: float, q: tuple[float, float, float]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(F, B, Q) of :func:`cv_step`, cached read-only: GPS / IMU periods repeat, so most dt recur."""
    F, B, Q = kalman.cv_transition(dt, 3), kalman.cv_input(dt, 3), kalman.cv_process_noise(dt, np.array(q), 3)
    for a in (F, B, Q):
        a.setflags(write=False)
    return F, B, Q


def pos_vel_update(
    x: np.ndarray,
    P: np.ndarray,
    p: np.ndarray,
    v: np.ndarray | None,
    sigma_p: float,
    sigma_v: float,
    gate: float | None,
) -> kalman.UpdateResult:
    """Fuse a position (and velocity) report: H = [I 0] or I6."""
    if v is None:
        H = np.hstack([np.eye(3), np.zeros((3, 3))])
        return kalman.update(x, P, np.asarray(p, float), H, np.eye(3) * sigma_p**2, gate)
    z = np.concatenate([np.asarray(p, float), np.asarray(v, float)])
    R = np.diag([sigma_p**2] * 3 + [sigma_v**2] * 3)
    return kalman.update(x, P, z, np.eye(6), R, gate)


def _initial(p: np.ndarray, v: np.ndarray | None, sigma_p: float, sigma_v_known: float, sigma_v_unknown: float):
    x = np.zeros(6)
    x[:3] = p
    if v is not None:
        x[3:] = v
    sv = sigma_v_known if v is not None else sigma_v_unknown
    return x, np.diag([sigma_p**2] * 3 + [sv**2] * 3)


class _GatedPosVel:
    """Shared machinery: delayed fusion + gate + re-initialisation after persistent rejection."""

    def __init__(self, step, history_s: float, reinit_after: int) -> None:
        self._df = DelayedFusion(step, history_s)
        self._reinit_after = reinit_after
        self._consecutive = 0
        self.n_rejected = 0
        self.n_reinit = 0

    def _fuse_pv(self, t, p, v, sigma_p, sigma_v, sigma_v_init, gate) -> str:
        p = np.asarray(p, dtype=float).reshape(3)
        v = None if v is None else np.asarray(v, dtype=float).reshape(3)
        if not np.isfinite(p).all() or (v is not None and not np.isfinite(v).all()):
            return "invalid"
        reinit = self._consecutive + 1 >= self._reinit_after

        def upd(x, P):
            if x is None:
                x0, P0 = _initial(p, v, sigma_p, sigma_v, sigma_v_init)
                return x0, P0, True, "initialised"
            res = pos_vel_update(x, P, p, v, sigma_p, sigma_v, gate)
            if res.accepted:
                return res.x, res.P, True, "accepted"
            if reinit:
                x0, P0 = _initial(p, v if v is not None else x[3:], sigma_p, sigma_v, sigma_v_init)
                return x0, P0, True, "reinitialised"
            return x, P, False, "rejected"

        fs = self._df.fuse_at(t, upd)
        if fs.status == "too_old":
            return "too_old"
        if fs.accepted:
            self._consecutive = 0
            if fs.info == "reinitialised":
                self.n_reinit += 1
        else:
            self._consecutive += 1
            self.n_rejected += 1
        return fs.info

    def _mk(self, t, x, P) -> InertialState | None:
        if x is None or t is None:
            return None
        return InertialState(float(t), x[:3].copy(), x[3:].copy(), P.copy())

    @property
    def state(self) -> InertialState | None:
        return self._mk(self._df.t, self._df.x, self._df.P)

    def predict(self, t_s: float) -> InertialState | None:
        x, P = self._df.peek(t_s)
        return self._mk(max(float(t_s), self._df.t) if self._df.t is not None else None, x, P)


class TargetCvFilter(_GatedPosVel):
    """Target position / velocity in E from its GPS (4.3.1)."""

    def __init__(self, cfg: TargetCvConfig | None = None) -> None:
        self.cfg = cfg or TargetCvConfig()
        self._q = np.array([self.cfg.q_accel_xy, self.cfg.q_accel_xy, self.cfg.q_accel_z])
        q = tuple(float(c) for c in self._q)  # the model cache's key, made once
        super().__init__(lambda x, P, dt, u: cv_step(x, P, dt, None, q), self.cfg.history_s,
                         self.cfg.reinit_after_rejections)

    def on_gps(self, sample: TargetGpsSample) -> str:
        c = self.cfg
        gate = c.nis_gate if sample.v_e_mps is not None else c.nis_gate_3dof
        return self._fuse_pv(sample.t_s, sample.p_e_m, sample.v_e_mps, c.sigma_pos_m, c.sigma_vel_mps,
                             c.init_sigma_vel_mps, gate)

    def propagate(self, t_s: float) -> None:
        """Optional: advance the filter clock (predict() works without it)."""
        self._df.propagate(t_s, None)


class VehicleInertialFilter(_GatedPosVel):
    """Vehicle position / velocity in E: accelerometer-driven, corrected by the autopilot's estimate."""

    def __init__(self, cfg: VehicleInertialConfig | None = None) -> None:
        self.cfg = cfg or VehicleInertialConfig()
        self._q = np.full(3, self.cfg.q_accel)
        q = tuple(float(c) for c in self._q)  # the model cache's key, made once
        super().__init__(lambda x, P, dt, u: cv_step(x, P, dt, u, q), self.cfg.history_s,
                         self.cfg.reinit_after_rejections)

    def propagate(self, t_s: float, a_e_mps2: np.ndarray) -> None:
        a = np.asarray(a_e_mps2, dtype=float).reshape(3)
        if not np.isfinite(a).all():
            a = self._df.last_u if self._df.last_u is not None else np.zeros(3)
        self._df.propagate(t_s, a)

    def on_nav(self, sample: VehicleNavSample) -> str:
        c = self.cfg
        return self._fuse_pv(sample.t_s, sample.p_e_m, sample.v_e_mps, c.sigma_pos_m, c.sigma_vel_mps,
                             c.init_sigma_vel_mps, c.nis_gate)

    def on_baro(self, sample: BaroSample) -> str:
        """Barometric altitude on z (only once initialised; biased, so loosely weighted)."""
        if not np.isfinite(sample.alt_m):
            return "invalid"
        H = np.zeros((1, 6))
        H[0, 2] = 1.0
        R = np.array([[self.cfg.sigma_baro_m**2]])

        def upd(x, P):
            if x is None:
                return None, None, False, "rejected"
            res = kalman.update(x, P, np.array([sample.alt_m]), H, R, kalman.chi2_threshold(1, 0.9999))
            return res.x, res.P, res.accepted, "accepted" if res.accepted else "rejected"

        fs = self._df.fuse_at(sample.t_s, upd)
        return fs.info if fs.status != "too_old" else "too_old"
