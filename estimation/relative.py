"""The relative position estimator of thesis 3.4, eq. (3.15), in the body-planar frame Q0.

States (frame Q0, origin at the vehicle's centre of gravity, axes E rotated by yaw):

- ``P_r`` (3): pad centre relative to the vehicle, z included (negative above the pad);
- ``V_r`` (3): the *inertial* relative velocity R_E^Q0 (dP_M - dP_E), resolved in Q0
  (this is what 3.4 initialises it to, and what the tracking feed-forward wants);
- optionally ``b`` (3): a slowly varying relative-acceleration bias (see below).

Propagation (one step of length dt, inputs held):

1. translate in the Q0 frame at the start of the step with the relative
   acceleration a_r = -a_vehicle_q0 + b (2.18 with the target at constant
   velocity, 2.17): P += V dt + a_r dt^2/2, V += a_r dt;
2. rotate the whole state into the new Q0: x <- R_z(-dpsi) x with
   dpsi = yaw_rate * dt integrated from the z gyro (the thesis's R_{dpsi}).

Why no "-2 (psi_dot x dP_r)" term: (3.15) writes a Coriolis term.  That term
belongs to a velocity state that is the *apparent* rate of change of P_r seen
in the rotating frame (then the full transport also has centrifugal and Euler
terms).  Our velocity state is the inertial relative velocity resolved in Q0,
for which the exact kinematics are dP_r/dt = V_r - w x P_r and
dV_r/dt = a_r - w x V_r (w = [0, 0, psi_dot]); those transport terms are
exactly what step 2 (rotating both vectors by -dpsi) integrates.  Adding the
thesis's -2 w x V on top of the rotation would count the frame rotation
twice, so we implement the rotation only and document the departure.

Vehicle acceleration input: ``vehicle_accel_q0_from_imu`` (accelerometer
specific force rotated by the estimated attitude, minus gravity — includes
drag and wind automatically, the preferred input) or
``vehicle_accel_q0_from_thrust`` (the model (2.15)/(2.18): estimated roll,
pitch and thrust, parasitic drag (2.13) with an optional wind estimate).

Improvement over the thesis (velocity lag ~460 ms): the known vehicle
acceleration is a model input, so the relative velocity follows the
vehicle's manoeuvres without waiting for vision to reveal them; what is left
to the process noise is the target's own acceleration.  The optional bias
state ``b`` absorbs what the input misses — a turning target's centripetal
acceleration (the arc), thrust-model / drag errors, the wind the thesis never
estimated — so a sustained relative acceleration produces no steady
velocity lag.

Late vision measurements are fused at their capture time by replay
(``estimation.delayed``).  NIS gating rejects outliers; after
``reinit_after_rejections`` consecutive rejections the filter re-initialises
on the measurement (a diverged estimate must not lock vision out forever).

API summary
-----------
- ``RelativeEstimatorConfig`` (frozen; YAML via ``config.loader``).
- ``RelativeEstimator(cfg)``:
  ``propagate(t_s, a_vehicle_q0_mps2, yaw_rate_radps)``;
  ``on_observation(obs: PadObservation, v_rel_init_q0_mps=None) -> FusionOutcome``;
  ``state -> RelativeState | None`` (current); ``predict(t_s) -> RelativeState | None``;
  ``is_lost(t_s) -> bool``; ``initialised``; ``reset()``; counters
  ``n_accepted``, ``n_rejected``, ``n_too_old``, ``n_too_new``; ``last_nis``.
- Pure step functions: ``relative_step(x, P, dt, a_vehicle_q0, yaw_rate, cfg)``,
  ``relative_update(x, P, z, R, gate) -> kalman.UpdateResult``,
  ``relative_initial_state(p_q0, cov_q0, v_q0, cfg) -> (x, P)``.
- Helpers: ``yaw_of(R_e_q)``, ``R_q0_e(yaw)``, ``yaw_rate_from_body_rates(R_e_q, rates_q)``,
  ``vehicle_accel_q0_from_imu(R_e_q, accel_q)``,
  ``vehicle_accel_q0_from_thrust(R_e_q, thrust_n, mass_kg, drag_mu_q, v_e_mps, wind_e_mps)``,
  ``relative_velocity_init_q0(yaw, v_target_e, v_vehicle_e)`` (3.4).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Callable, Literal

import numpy as np
from scipy.spatial.transform import Rotation

from config.loader import param
from estimation import kalman
from estimation.delayed import DelayedFusion
from estimation.measurements import PadObservation
from estimation.rotations import as_matrix, yaw_from_matrix

G_MPS2 = 9.80665


# --------------------------------------------------------------------------- config


@dataclass(frozen=True)
class RelativeEstimatorConfig:
    """Tuning of the relative estimator (3.15). Defaults suit the thesis simulation."""

    q_accel_xy: float = param(
        0.1, min=1e-6, max=1e3, unit="m^2/s^3",
        doc="white relative-acceleration spectral density, horizontal (target manoeuvres, input noise)",
    )
    q_accel_z: float = param(0.2, min=1e-6, max=1e3, unit="m^2/s^3", doc="same, vertical (deck heave)")
    estimate_accel_bias: bool = True
    q_bias: float = param(
        0.02, min=1e-9, max=1e2, unit="m^2/s^5",
        doc="random-walk density of the relative-acceleration bias (wind, target turn)",
    )
    init_vel_sigma_mps: float = param(1.0, min=1e-3, max=100.0, unit="m/s", doc="velocity prior sigma at init")
    init_bias_sigma_mps2: float = param(0.5, min=1e-4, max=50.0, unit="m/s^2")
    history_s: float = param(0.5, min=0.02, max=5.0, unit="s", doc="replay horizon for late measurements")
    max_lead_s: float = param(
        0.25, min=0.0, max=5.0, unit="s",
        doc="refuse a measurement stamped more than this after the newest IMU sample (a bad clock would "
            "otherwise carry the filter ahead and freeze it: estimation/delayed.py)")
    nis_gate: float = param(
        16.27, min=1.0, max=1e6, doc="chi-square gate on the 3-dof NIS (16.27 = 99.9 %)"
    )
    reinit_after_rejections: int = param(
        5, min=1, max=1000, doc="consecutive gated measurements that force a re-initialisation"
    )
    lost_timeout_s: float = param(
        1.0, min=0.05, max=60.0, unit="s", doc="target lost after this long without an accepted measurement"
    )
    min_meas_sigma_m: float = param(
        0.005, min=0.0, max=1.0, unit="m", doc="floor on measurement sigma (guards a too-confident detector)"
    )
    # -- issue 11: manoeuvring targets and camera timing (defaults = the filter before it) ----------
    target_model: Literal["cv", "singer"] = param(
        "cv", doc="'cv': constant-velocity target, the bias b a random walk (q_bias); 'singer': b is the "
                  "target's manoeuvre acceleration, a first-order Markov (Singer) process (singer_*)")
    singer_sigma_mps2: float = param(
        1.0, min=1e-3, max=20.0, unit="m/s^2", doc="Singer: std of the target's manoeuvre acceleration, per axis")
    singer_tau_s: float = param(2.0, min=0.05, max=600.0, unit="s", doc="Singer: correlation time of a manoeuvre")
    estimate_time_offset: bool = param(
        False, doc="estimate the camera-to-IMU time offset tau (t_capture = stamp + tau) as a filter state")
    time_offset_init_s: float = param(
        0.0, min=-0.5, max=0.5, unit="s", doc="tau at start: 0 = the configured camera delay is right")
    time_offset_sigma_s: float = param(0.03, min=1e-4, max=0.5, unit="s", doc="prior std of tau")
    q_time_offset: float = param(1e-7, min=0.0, max=1e-2, unit="s^2/s", doc="random-walk density of tau (clock drift)")
    time_offset_max_s: float = param(0.2, min=0.0, max=0.5, unit="s", doc="|tau| clipped here (a sanity bound)")
    stamp_jitter_s: float = param(
        0.005, min=0.0, max=0.2, unit="s", doc="white stamp jitter: R += jitter^2 H_tau H_tau^T (timing x rate)")

    @property
    def n_vec(self) -> int:
        """Entries of the state that are 3-vectors in Q0 (rotate with the frame): P_r, V_r (, b)."""
        return 9 if (self.estimate_accel_bias or self.target_model == "singer") else 6

    @property
    def has_accel(self) -> bool:
        return self.n_vec == 9

    @property
    def n_states(self) -> int:
        return self.n_vec + (1 if self.estimate_time_offset else 0)

    @property
    def i_tau(self) -> int | None:
        """Index of the time-offset state tau, None when it is not estimated."""
        return self.n_vec if self.estimate_time_offset else None


# --------------------------------------------------------------------------- helpers


def _Rz(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def yaw_of(R_e_q: Rotation | np.ndarray) -> float:
    """Heading psi of an ENU/FLU attitude (Z-Y-X Euler), radians (a Rotation or its matrix)."""
    M = as_matrix(R_e_q)
    return float(np.arctan2(M[1, 0], M[0, 0]))


def R_q0_e(yaw_rad: float) -> np.ndarray:
    """Matrix rotating vectors from E into Q0 (thesis R_E^{Q0})."""
    return _Rz(-yaw_rad)


def yaw_rate_from_body_rates(R_e_q: Rotation | np.ndarray, rates_q_radps: np.ndarray) -> float:
    """psi_dot = (q sin(phi) + r cos(phi)) / cos(theta) for R = Rz(psi) Ry(theta) Rx(phi)."""
    # Z-Y-X Euler angles straight from the matrix (scipy's as_euler is ~20x slower and
    # this runs at IMU rate): R[2,0] = -sin(theta), R[2,1] / R[2,2] = tan(phi).
    M = as_matrix(R_e_q)
    theta = -math.asin(min(max(float(M[2, 0]), -1.0), 1.0))
    phi = math.atan2(M[2, 1], M[2, 2])
    q, r = float(rates_q_radps[1]), float(rates_q_radps[2])
    c = math.cos(theta)
    if abs(c) < 1e-3:  # at +-90 deg pitch yaw is undefined; a quadrotor never flies there
        c = math.copysign(1e-3, c)
    return float((q * math.sin(phi) + r * math.cos(phi)) / c)


def vehicle_accel_q0_from_imu(R_e_q: Rotation | np.ndarray, accel_q_mps2: np.ndarray) -> np.ndarray:
    """Vehicle acceleration in Q0 from the accelerometer (2.19): R_E^Q0 (R_Q^E f - g z_E).

    Specific force already contains thrust and every aerodynamic force, so
    drag and wind need no model here.  ``R_e_q`` may be the attitude matrix (the IMU-rate fast path).
    """
    M = as_matrix(R_e_q)
    a_e = M @ np.asarray(accel_q_mps2, dtype=float)
    # R_z(-yaw) a_e written out (c = cos yaw, s = sin yaw): _Rz + a 3x3 matmul cost more than the rest.
    yaw = yaw_from_matrix(M)
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([c * a_e[0] + s * a_e[1], -s * a_e[0] + c * a_e[1], a_e[2] - G_MPS2])


def drag_force_e(
    R_e_q: Rotation, drag_mu_q: np.ndarray, v_e_mps: np.ndarray, wind_e_mps: np.ndarray | None = None
) -> np.ndarray:
    """Parasitic drag (2.13): sgn(v_w - v) * mu_E * (v_w - v)^2, mu_E = |R_Q^E mu_Q|."""
    v_air = (np.zeros(3) if wind_e_mps is None else np.asarray(wind_e_mps, float)) - np.asarray(v_e_mps, float)
    mu_e = np.abs(R_e_q.apply(np.asarray(drag_mu_q, dtype=float)))
    return np.sign(v_air) * mu_e * v_air * v_air


def vehicle_accel_q0_from_thrust(
    R_e_q: Rotation,
    thrust_n: float,
    mass_kg: float,
    drag_mu_q: np.ndarray,
    v_e_mps: np.ndarray,
    wind_e_mps: np.ndarray | None = None,
) -> np.ndarray:
    """Vehicle acceleration in Q0 from the model (2.15): (R [0,0,u_z] + F_d)/m - g."""
    if not mass_kg > 0.0:
        raise ValueError(f"vehicle_accel_q0_from_thrust: mass_kg must be > 0, got {mass_kg}")
    f_e = R_e_q.apply(np.array([0.0, 0.0, float(thrust_n)])) + drag_force_e(R_e_q, drag_mu_q, v_e_mps, wind_e_mps)
    a_e = f_e / mass_kg - np.array([0.0, 0.0, G_MPS2])
    return R_q0_e(yaw_of(R_e_q)) @ a_e


def relative_velocity_init_q0(yaw_rad: float, v_target_e_mps: np.ndarray, v_vehicle_e_mps: np.ndarray) -> np.ndarray:
    """3.4: velocity states initialised to R_E^Q0 (dP_s - dP_E) from the inertial estimates."""
    return R_q0_e(yaw_rad) @ (np.asarray(v_target_e_mps, float) - np.asarray(v_vehicle_e_mps, float))


# --------------------------------------------------------------------------- pure filter


def _singer_axis(dt: float, q_white: float, cfg: RelativeEstimatorConfig) -> tuple[np.ndarray, np.ndarray]:
    """(F, Q) of one axis [p, v, a] of p' = v, v' = a + w1, a' = -a / tau_m + w2 (Singer), by Van Loan.

    w1: the white relative acceleration (q_white); w2: density 2 sigma_m^2 / tau_m, so the
    manoeuvre acceleration has the stationary std sigma_m.
    """
    return _singer_F_axis(dt, cfg), _singer_Q_axis(dt, q_white, _singer_Q_manoeuvre(dt, cfg))


# Closed forms, not kalman.van_loan: delayed fusion splits steps at every capture time, so dt
# rarely repeats and a matrix exponential per step cost 10x the rest of a landing.  Split in three
# because a step needs F once and the manoeuvre part of Q once for all three axes (they share alpha
# and sigma_m; only the white part q_white differs): building each axis's (F, Q) whole cost four
# quadratures per step for one's worth of numbers.  Same operations in the same order as the whole
# (F, Q) of one axis, so the same bits.


def _singer_F_axis(dt: float, cfg: RelativeEstimatorConfig) -> np.ndarray:
    """Transition of one axis [p, v, a] over dt."""
    F = np.eye(3)
    F[0, 1] = dt
    F[0, 2], F[1, 2], F[2, 2] = _singer_column_at(dt, 1.0 / cfg.singer_tau_s)
    return F


def _singer_Q_manoeuvre(dt: float, cfg: RelativeEstimatorConfig) -> np.ndarray:
    """q_a int_0^dt c(s) c(s)^T ds, c the transition's acceleration column (Gauss-Legendre, exact to
    round-off for this smooth integrand): the manoeuvre acceleration's share of one axis's Q."""
    alpha = 1.0 / cfg.singer_tau_s
    q_a = 2.0 * cfg.singer_sigma_mps2**2 * alpha
    nodes, weights = _GL
    c = _singer_column(0.5 * dt * (nodes + 1.0), alpha)
    return q_a * (0.5 * dt) * (c * weights) @ c.T


def _singer_Q_axis(dt: float, q_white: float, Q_manoeuvre: np.ndarray) -> np.ndarray:
    """One axis's Q: the manoeuvre part plus the white relative acceleration on [p, v]."""
    Q = Q_manoeuvre.copy()
    # Q[:2, :2] += q_white [[dt^3/3, dt^2/2], [dt^2/2, dt]], element by element (the same sums)
    c = q_white * (dt**2 / 2.0)
    Q[0, 0] += q_white * (dt**3 / 3.0)
    Q[0, 1] += c
    Q[1, 0] += c
    Q[1, 1] += q_white * dt
    return kalman.symmetrise(Q)


_GL = np.polynomial.legendre.leggauss(8)


def _singer_column(s: np.ndarray, alpha: float) -> np.ndarray:
    """Third column of the Singer transition at times s (3 x len(s)): how an acceleration at 0 has
    moved [p, v, a] by s.  Series for small alpha s, where the closed form cancels."""
    x = alpha * s
    small = x < 1e-3
    out = np.empty((3, x.shape[0]))
    # alpha > 0: no division can fail.  Only the branch(es) some node needs are evaluated (the
    # any / all on a list: numpy's reductions cost more than these few nodes).
    flags = small.tolist()
    if all(flags):
        out[0] = s * s * (0.5 - x / 6.0 + x * x / 24.0)
        out[1] = s * (1.0 - 0.5 * x + x * x / 6.0)
    else:
        m = np.expm1(-x)
        if any(flags):
            out[0] = np.where(small, s * s * (0.5 - x / 6.0 + x * x / 24.0), (x + m) / (alpha * alpha))
            out[1] = np.where(small, s * (1.0 - 0.5 * x + x * x / 6.0), -m / alpha)
        else:
            out[0] = (x + m) / (alpha * alpha)
            out[1] = -m / alpha
    out[2] = np.exp(-x)
    return out


def _singer_column_at(s: float, alpha: float) -> tuple[float, float, float]:
    """:func:`_singer_column` at one time s, on floats: the same operations (numpy's exp / expm1 on a
    scalar run the same loop as on an array), without the array machinery of a 1-element call."""
    x = alpha * s
    if x < 1e-3:
        c0 = s * s * (0.5 - x / 6.0 + x * x / 24.0)
        c1 = s * (1.0 - 0.5 * x + x * x / 6.0)
    else:
        m = float(np.expm1(-x))
        c0 = (x + m) / (alpha * alpha)
        c1 = -m / alpha
    return c0, c1, float(np.exp(-x))


def _process_noise(dt: float, cfg: RelativeEstimatorConfig) -> np.ndarray:
    if cfg.target_model == "singer":
        Q = np.zeros((cfg.n_states, cfg.n_states))
        Qm = _singer_Q_manoeuvre(dt, cfg)
        Q_xy = _singer_Q_axis(dt, float(cfg.q_accel_xy), Qm)
        # axis i is states [i, 3 + i, 6 + i]: the strided view is that 3x3 block
        Q[0:9:3, 0:9:3] = Q_xy
        Q[1:9:3, 1:9:3] = Q_xy
        Q[2:9:3, 2:9:3] = _singer_Q_axis(dt, float(cfg.q_accel_z), Qm)
        if cfg.i_tau is not None:
            Q[cfg.i_tau, cfg.i_tau] = cfg.q_time_offset * dt
        return Q
    q = np.array([cfg.q_accel_xy, cfg.q_accel_xy, cfg.q_accel_z])
    Qcv = kalman.cv_process_noise(dt, q, 3)
    if cfg.estimate_time_offset:
        Qfull = np.zeros((cfg.n_states, cfg.n_states))
        Qfull[: cfg.n_vec, : cfg.n_vec] = _process_noise(dt, _legacy_part(cfg))
        Qfull[cfg.i_tau, cfg.i_tau] = cfg.q_time_offset * dt
        return Qfull
    if not cfg.estimate_accel_bias:
        return Qcv
    n = 9
    Q = np.zeros((n, n))
    Q[:6, :6] = Qcv
    # White jerk on the bias (triple integrator), closed form of Van Loan.
    qb = cfg.q_bias
    blk = qb * np.array(
        [
            [dt**5 / 20.0, dt**4 / 8.0, dt**3 / 6.0],
            [dt**4 / 8.0, dt**3 / 3.0, dt**2 / 2.0],
            [dt**3 / 6.0, dt**2 / 2.0, dt],
        ]
    )
    for i in range(3):
        Q[i:9:3, i:9:3] += blk
    return Q


def _legacy_part(cfg: RelativeEstimatorConfig) -> RelativeEstimatorConfig:
    """The same config without the time-offset state (its vector part is the filter before issue 11)."""
    import dataclasses

    return dataclasses.replace(cfg, estimate_time_offset=False)


def _transition(dt: float, cfg: RelativeEstimatorConfig) -> tuple[np.ndarray, np.ndarray]:
    """(F, B) for the translation part; B maps the relative-acceleration input."""
    n = cfg.n_states
    if cfg.target_model == "singer" or cfg.estimate_time_offset:
        F, B = np.eye(n), np.zeros((n, 3))
        if cfg.target_model == "singer":
            # each axis [i, 3 + i, 6 + i] gets _singer_F_axis; B[:6] = kalman.cv_input(dt, 3): set entry by entry
            c0, c1, e = _singer_column_at(dt, 1.0 / cfg.singer_tau_s)
            h = 0.5 * dt * dt
            for i in range(3):
                F[i, 3 + i] = dt
                F[i, 6 + i] = c0
                F[3 + i, 6 + i] = c1
                F[6 + i, 6 + i] = e
                B[i, i] = h
                B[3 + i, i] = dt
        else:
            F6, B6 = _transition(dt, _legacy_part(cfg))
            F[: cfg.n_vec, : cfg.n_vec] = F6
            B[: cfg.n_vec] = B6
        return F, B  # tau (when estimated) is constant: F = 1
    F6 = kalman.cv_transition(dt, 3)
    B6 = kalman.cv_input(dt, 3)
    if not cfg.estimate_accel_bias:
        return F6, B6
    F = np.eye(9)
    F[:6, :6] = F6
    F[:6, 6:9] = B6
    B = np.zeros((9, 3))
    B[:6] = B6
    return F, B


@lru_cache(maxsize=256)
def _model(dt: float, cfg: RelativeEstimatorConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(F, B, Q) for one dt; cached because IMU / control periods repeat exactly."""
    F, B = _transition(dt, cfg)
    Q = _process_noise(dt, cfg)
    for a in (F, B, Q):
        a.setflags(write=False)
    return F, B, Q


def relative_step(
    x: np.ndarray,
    P: np.ndarray,
    dt: float,
    a_vehicle_q0_mps2: np.ndarray,
    yaw_rate_radps: float,
    cfg: RelativeEstimatorConfig,
) -> tuple[np.ndarray, np.ndarray]:
    """One prediction step of (3.15): translate with a_r = -a_vehicle (+ b), then rotate by -dpsi."""
    F, B, Q = _model(float(dt), cfg)
    x, P = kalman.predict(x, P, F, Q, B, -np.asarray(a_vehicle_q0_mps2, dtype=float))
    dpsi = float(yaw_rate_radps) * dt
    if dpsi != 0.0:
        x, P = rotate_state_blocks(x, P, _Rz(-dpsi), cfg.n_vec)
    return x, P


def rotate_state_blocks(x: np.ndarray, P: np.ndarray, Rm: np.ndarray, n_vec: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """x <- T x, P <- T P T^T for T = blockdiag(Rm, Rm, ..., I): every 3-vector of the state rotated by Rm.

    ``n_vec``: the leading entries that are 3-vectors (the rest, the time offset, are scalars that do
    not turn with the frame); None = all.  Done on the (blocks x 3) views instead of building the
    n x n T: the same products, a few numpy calls fewer at IMU rate.
    """
    n = x.shape[0]
    if n_vec is not None and n_vec < n:
        xv, Pv = rotate_state_blocks(x[:n_vec], P[:n_vec, :n_vec], Rm)
        nb = n_vec // 3
        cross = (Rm @ P[:n_vec, n_vec:].reshape(nb, 3, -1)).reshape(n_vec, -1)  # T_v P_vs
        x2 = x.copy()
        x2[:n_vec] = xv
        P2 = P.copy()
        P2[:n_vec, :n_vec] = Pv
        P2[:n_vec, n_vec:] = cross
        P2[n_vec:, :n_vec] = cross.T
        return x2, P2
    nb = n // 3
    x2 = (x.reshape(nb, 3) @ Rm.T).reshape(-1)
    # P as nb x nb blocks of 3x3: block (i, j) -> Rm P_ij Rm^T
    B = P.reshape(nb, 3, nb, 3).transpose(0, 2, 1, 3)
    P2 = (Rm @ B @ Rm.T).transpose(0, 2, 1, 3).reshape(P.shape)
    return x2, kalman.symmetrise(P2)


def relative_update(
    x: np.ndarray, P: np.ndarray, z_q0_m: np.ndarray, R_q0_m2: np.ndarray, gate: float | None
) -> kalman.UpdateResult:
    """Vision update: P_r measured directly (H = [I 0 (0)])."""
    H = np.zeros((3, x.shape[0]))
    H[:, :3] = np.eye(3)
    return kalman.update(x, P, z_q0_m, H, R_q0_m2, gate)


def time_offset_jacobian(x: np.ndarray, omega_q0_radps: np.ndarray | None) -> np.ndarray:
    """H_tau = d z / d tau = V_r - omega x P_r: how a measurement moves when its true capture time does.

    A frame stamped t_s was exposed at t_s + tau.  Fused at t_f = t_s + tau_hat and de-rotated with
    the attitude at t_f, it reads z = P_r(t_f) + (tau - tau_hat) (dP_r/dt - omega_t x P_r): the apparent
    motion of P_r in Q0 (V_r - psi_dot z x P_r, the frame turning) plus the tilt the camera made in
    the error (omega_t = omega - psi_dot z, the de-rotation at the wrong instant): together
    V_r - omega x P_r with omega the body rate resolved in Q0.
    """
    if omega_q0_radps is None:
        return x[3:6] - np.zeros(3)  # (a new array, as with a rate)
    w0, w1, w2 = np.asarray(omega_q0_radps, dtype=float).tolist()
    p0, p1, p2 = x[:3].tolist()
    # omega x P_r written out, in np.cross's own order (a1 b2 - a2 b1, ...): the same bits, ~15x cheaper
    return x[3:6] - np.array([w1 * p2 - w2 * p1, w2 * p0 - w0 * p2, w0 * p1 - w1 * p0])


def relative_update_timed(
    x: np.ndarray, P: np.ndarray, z_q0_m: np.ndarray, R_q0_m2: np.ndarray, gate: float | None,
    cfg: RelativeEstimatorConfig, tau_used_s: float, omega_q0_radps: np.ndarray | None,
) -> kalman.UpdateResult:
    """Vision update with the time-offset state: z = P_r + (tau - tau_used) H_tau (linearised, see
    :func:`time_offset_jacobian`), R += jitter^2 H_tau H_tau^T.  ``tau_used_s`` is the offset the
    measurement was fused at (t_f = stamp + tau_used)."""
    it = cfg.i_tau
    H = np.zeros((3, x.shape[0]))
    H[:, :3] = np.eye(3)
    h_tau = time_offset_jacobian(x, omega_q0_radps)
    H[:, it] = h_tau
    R = R_q0_m2 + cfg.stamp_jitter_s**2 * np.outer(h_tau, h_tau)
    z_lin = np.asarray(z_q0_m, dtype=float) + tau_used_s * h_tau  # y = z - P_r - (tau - tau_used) H_tau
    res = kalman.update(x, P, z_lin, H, R, gate)
    if res.accepted and abs(res.x[it]) > cfg.time_offset_max_s:
        xx = res.x.copy()
        xx[it] = math.copysign(cfg.time_offset_max_s, xx[it])
        res = kalman.UpdateResult(xx, res.P, res.y, res.S, res.nis, True)
    return res


def relative_initial_state(
    p_q0_m: np.ndarray, cov_q0_m2: np.ndarray, v_q0_mps: np.ndarray | None, cfg: RelativeEstimatorConfig
) -> tuple[np.ndarray, np.ndarray]:
    """Initialisation of 3.4: position = the measurement, velocity = inertial estimate (or 0)."""
    n = cfg.n_states
    x = np.zeros(n)
    P = np.zeros((n, n))
    x[:3] = p_q0_m
    P[:3, :3] = cov_q0_m2
    if v_q0_mps is not None:
        x[3:6] = v_q0_mps
    P[3:6, 3:6] = np.eye(3) * cfg.init_vel_sigma_mps**2
    if cfg.has_accel:
        P[6:9, 6:9] = np.eye(3) * (cfg.init_bias_sigma_mps2 if cfg.target_model == "cv" else cfg.singer_sigma_mps2)**2
    if cfg.i_tau is not None:
        x[cfg.i_tau] = cfg.time_offset_init_s
        P[cfg.i_tau, cfg.i_tau] = cfg.time_offset_sigma_s**2
    return x, P


# --------------------------------------------------------------------------- class


@dataclass(frozen=True, eq=False)
class RelativeState:
    t_s: float
    p_rel_q0_m: np.ndarray
    v_rel_q0_mps: np.ndarray
    accel_bias_q0_mps2: np.ndarray  # 'cv': the relative-acceleration bias; 'singer': the target's manoeuvre
    cov: np.ndarray  # full state covariance
    time_offset_s: float = float("nan")  # tau (t_capture = stamp + tau), nan when not estimated
    time_offset_sigma_s: float = float("nan")

    @property
    def pos_sigma_m(self) -> np.ndarray:
        return np.sqrt(np.clip(np.diag(self.cov)[:3], 0.0, None))


@dataclass(frozen=True)
class FusionOutcome:
    status: str  # accepted | initialised | reinitialised | rejected | too_old | too_new | invalid
    nis: float = float("nan")
    replayed_steps: int = 0

    @property
    def accepted(self) -> bool:
        return self.status in ("accepted", "initialised", "reinitialised")


def _clean_measurement(obs: PadObservation, cfg: RelativeEstimatorConfig) -> tuple[np.ndarray, np.ndarray] | None:
    z = np.asarray(obs.p_rel_q0_m, dtype=float).reshape(-1)
    R = np.asarray(obs.cov_q0_m2, dtype=float)
    if z.shape != (3,) or R.shape != (3, 3) or not (np.isfinite(z).all() and np.isfinite(R).all()):
        return None
    R = kalman.symmetrise(R)
    try:
        w = np.linalg.eigvalsh(R)
    except np.linalg.LinAlgError:
        return None
    if w.min() < -1e-12:
        return None
    R = R + np.eye(3) * cfg.min_meas_sigma_m**2
    return z, R


class RelativeEstimator:
    """Stateful relative estimator (3.15) with delayed fusion; see module docstring."""

    def __init__(self, cfg: RelativeEstimatorConfig | None = None) -> None:
        self.cfg = cfg or RelativeEstimatorConfig()
        self._df = DelayedFusion(self._step, self.cfg.history_s, self.cfg.max_lead_s)
        self.reset()

    def _step(self, x: np.ndarray, P: np.ndarray, dt: float, u: tuple[np.ndarray, float]) -> tuple[np.ndarray, np.ndarray]:
        a, r = u if u is not None else (np.zeros(3), 0.0)
        return relative_step(x, P, dt, a, r, self.cfg)

    def reset(self) -> None:
        self._df.reset()
        self.t_last_accept_s: float | None = None
        self.n_accepted = 0
        self.n_rejected = 0
        self.n_too_old = 0
        self.n_too_new = 0
        self.n_invalid = 0
        self.n_reinit = 0
        self._consecutive_rejections = 0
        self.last_nis = float("nan")
        # Vision lock-out: the longest stretch (capture time) between two accepted measurements
        # with rejections in between, this landing.
        self._t_first_reject_s: float | None = None
        self.longest_rejection_s = 0.0
        # tau carried across re-initialisations (a diverged position says nothing about the clock)
        self._tau: tuple[float, float] | None = None

    @property
    def initialised(self) -> bool:
        return self._df.x is not None

    @property
    def t_s(self) -> float | None:
        return self._df.t

    def propagate(self, t_s: float, a_vehicle_q0_mps2: np.ndarray, yaw_rate_radps: float) -> None:
        """Advance to ``t_s``; the inputs are held over the interval since the last call."""
        a = np.asarray(a_vehicle_q0_mps2, dtype=float).reshape(3)
        r = float(yaw_rate_radps)
        if not (np.isfinite(a).all() and math.isfinite(r)):
            # A corrupt IMU sample must not poison the state: hold the last input.
            last = self._df.last_u
            a, r = last if last is not None else (np.zeros(3), 0.0)
        self._df.propagate(t_s, (a, r))

    @property
    def time_offset_s(self) -> float:
        """Current tau estimate (t_capture = stamp + tau); the configured start before a fix."""
        it = self.cfg.i_tau
        if it is None:
            return 0.0
        if self._df.x is not None:
            return float(self._df.x[it])
        return self._tau[0] if self._tau is not None else self.cfg.time_offset_init_s

    @property
    def time_offset_sigma_s(self) -> float:
        it = self.cfg.i_tau
        if it is None:
            return float("nan")
        if self._df.P is not None:
            return math.sqrt(max(float(self._df.P[it, it]), 0.0))
        return math.sqrt(self._tau[1]) if self._tau is not None else self.cfg.time_offset_sigma_s

    def on_observation(self, obs: PadObservation,
                       v_rel_init_q0_mps: np.ndarray | Callable[[], np.ndarray | None] | None = None,
                       omega_q0_radps: np.ndarray | None = None, tau_used_s: float | None = None) -> FusionOutcome:
        """Fuse one pad measurement at its capture time (replaying if late).

        ``v_rel_init_q0_mps`` (the 3.4 velocity prior, used only when the filter (re-)initialises)
        may be a function returning it, called only then (the Lander's costs a target prediction).

        With the time-offset state, ``obs.t_capture_s`` is the time it is fused at (the stamp +
        ``tau_used_s``; the Lander re-stamps and re-de-rotates it), and ``omega_q0_radps`` the body
        rate in Q0 there (see :func:`time_offset_jacobian`).
        """
        clean = _clean_measurement(obs, self.cfg)
        if clean is None:
            self.n_invalid += 1
            return FusionOutcome("invalid")
        z, R = clean
        v0_memo: list[np.ndarray | None] = []

        def v0_now() -> np.ndarray | None:
            if not v0_memo:
                v = v_rel_init_q0_mps() if callable(v_rel_init_q0_mps) else v_rel_init_q0_mps
                v0_memo.append(None if v is None else np.asarray(v, dtype=float).reshape(3))
            return v0_memo[0]
        cfg = self.cfg
        reinit = self._consecutive_rejections + 1 >= cfg.reinit_after_rejections
        it = cfg.i_tau
        tau_used = self.time_offset_s if tau_used_s is None else float(tau_used_s)

        def init(v: np.ndarray | None, x_old: np.ndarray | None, P_old: np.ndarray | None):
            x0, P0 = relative_initial_state(z, R, v, cfg)
            if it is not None:
                if x_old is not None:
                    x0[it], P0[it, it] = x_old[it], P_old[it, it]
                elif self._tau is not None:
                    x0[it], P0[it, it] = self._tau
            return x0, P0

        def upd(x, P):
            if x is None:
                x0, P0 = init(v0_now(), None, None)
                return x0, P0, True, ("initialised", float("nan"))
            if it is None:
                res = relative_update(x, P, z, R, cfg.nis_gate)
            else:
                res = relative_update_timed(x, P, z, R, cfg.nis_gate, cfg, tau_used, omega_q0_radps)
            if res.accepted:
                return res.x, res.P, True, ("accepted", res.nis)
            if reinit:
                # Keep the velocity estimate (best we have) but restart position and bias.
                v0 = v0_now()
                x0, P0 = init(x[3:6] if v0 is None else v0, x, P)
                return x0, P0, True, ("reinitialised", res.nis)
            return x, P, False, ("rejected", res.nis)

        fs = self._df.fuse_at(obs.t_capture_s, upd)
        if fs.status == "too_old":
            self.n_too_old += 1
            return FusionOutcome("too_old")
        if fs.status == "too_new":
            self.n_too_new += 1
            return FusionOutcome("too_new")
        status, value = fs.info
        self.last_nis = value
        tc = float(obs.t_capture_s)
        if fs.accepted:
            if self._t_first_reject_s is not None and self.t_last_accept_s is not None:
                self.longest_rejection_s = max(self.longest_rejection_s, tc - self.t_last_accept_s)
            self._t_first_reject_s = None
            self._consecutive_rejections = 0
            self.n_accepted += 1
            if status == "reinitialised":
                self.n_reinit += 1
            self.t_last_accept_s = max(self.t_last_accept_s or -np.inf, tc)
            if it is not None and self._df.x is not None:
                self._tau = (float(self._df.x[it]), float(self._df.P[it, it]))
        else:
            if self._t_first_reject_s is None:
                self._t_first_reject_s = tc
            self._consecutive_rejections += 1
            self.n_rejected += 1
        return FusionOutcome(status, value, fs.replayed_steps)

    def _state(self, t: float | None, x: np.ndarray | None, P: np.ndarray | None) -> RelativeState | None:
        if x is None or t is None:
            return None
        b = x[6:9].copy() if self.cfg.has_accel else np.zeros(3)
        it = self.cfg.i_tau
        if it is None:
            return RelativeState(t, x[:3].copy(), x[3:6].copy(), b, P.copy())
        return RelativeState(t, x[:3].copy(), x[3:6].copy(), b, P.copy(), float(x[it]),
                             math.sqrt(max(float(P[it, it]), 0.0)))

    @property
    def state(self) -> RelativeState | None:
        """Estimate at the filter's current time."""
        return self._state(self._df.t, self._df.x, self._df.P)

    def predict(self, t_s: float) -> RelativeState | None:
        """Estimate extrapolated to ``t_s`` with the last inputs (windowing, blind descent); no side effects."""
        x, P = self._df.peek(t_s)
        t = max(float(t_s), self._df.t) if self._df.t is not None else None
        return self._state(t, x, P)

    def is_lost(self, t_s: float | None = None) -> bool:
        """True when never initialised or no measurement accepted for ``lost_timeout_s``."""
        if not self.initialised or self.t_last_accept_s is None:
            return True
        t = self._df.t if t_s is None else float(t_s)
        return (t - self.t_last_accept_s) > self.cfg.lost_timeout_s
