"""Height estimator of thesis 3.6, eqs. (3.20)-(3.25).

States (3.20), variant ``"relative"`` (target-tracking stage):
``x = [z, dz, b_baro, b_sonar]`` with

- ``z``: height of the vehicle's centre of gravity above the *pad* (what the
  camera measures, (3.25));
- ``b_sonar`` (3.22): offset between the sonar's reference (whatever is under
  the vehicle) and the pad, so y_sonar = z + b_sonar (3.24) — non-zero when
  the pad sits on a raised deck and the vehicle is beside it;
- ``b_baro`` (3.21): offset between the barometer and the sonar reference,
  so y_baro = z + b_baro + b_sonar, first row of (3.23); the second row of
  (3.23) measures dz from the low-level (autopilot) climb rate.

Departure from the thesis: the pad's vertical velocity ``w`` (``q_deck_accel`` > 0, relative
variant only; config/lander_ship.yaml sets it, lander_tuned does not: see below).  (3.20)-(3.25) assume a pad that never moves vertically, so
the climb rate of (3.23) row 2 -- the *vehicle's* vertical velocity -- is taken for the rate above
the pad, and a ship's heave is fought as a bias.  On the ship world (1 m of heave at 8 s, 0.79 m/s
of deck speed) the estimate was 0.5-1 m high at contact and the vehicle met the rising deck at
~1 m/s.  With ``x = [z, dz, b_baro, b_sonar, w]``, dz still the rate above the pad:

- z' = dz, dz' = a_z - a_p, b_baro' = w (the barometer's offset to the pad *is* the pad's height
  over the barometer's zero), w' = a_p, with the pad's acceleration a_p white noise of density
  ``q_deck_accel`` (a random-walk deck velocity; Q from the exact integral, see ``_height_model``);
- the climb rate measures dz + w ([0 1 0 0 1]); sonar (the deck under the vehicle heaves with the
  pad) and camera heights are unchanged.

w is observable because the camera and sonar measure z while the IMU and the climb rate measure the
vehicle's own motion.  On a pad that does not move it costs some noise on dz (a synthetic descent:
0.06 -> 0.09 m/s RMS at 0.2 m^2/s^3; tests/test_estimation_height.py).  Off (0) it is the thesis's
four-state filter, bit for bit.  Assumed: the sonar sees the heaving deck (b_baro' = w holds over
it); beside the ship, over the sea, it is b_sonar that would move at w, as wrong as the four-state
filter was there (the final descent's deck-edge check covers it).  w is a random walk: with neither
camera nor sonar it keeps its last value (a Gauss-Markov w decaying to 0 would be safer; open).
Why it is not on for every pad: a sonar drop past a raised deck's edge is a heave to this model.  In
the blind final w's variance grows, a 0.3 m drop is accepted as the pad moving down, the height
estimate follows the sonar and the Lander's deck-edge check (reading minus estimate) sees nothing
(zigzag_hard seed 2, rendered: w = -0.6 m/s in one reading, touchdown on the ground 1.1 m off).

Variant ``"inertial"`` (rendezvous / acquisition): ``x = [z, dz, b_baro]``
with z the height above the sonar's reference (ground); y_baro = z + b_baro,
y_sonar = z; no camera.

Prediction: the z component of (2.2), z_ddot = a_z, with the measured
vertical acceleration as input (``vertical_accel_from_imu``: (R_Q^E f)_z - g);
the biases are random walks.  Sonar goes through the 2.3.1 pre-filter
(``estimation.sonar_prefilter``) with the filter's own prediction of the
reading as the reference; sonar distance is tilt-corrected when the attitude
is given.  In the relative variant the first barometer reading after the
camera tied the filter to the pad captures b_baro, and the first sonar reading
(and any new sonar level the pre-filter confirms) captures b_sonar: offsets of
metres (a raised deck, a roof) are then learnt, not gated out.  Camera heights are late and fused at capture time by replay.

API summary
-----------
- ``HeightEstimatorConfig`` (frozen).
- ``HeightEstimator(cfg)``: ``propagate(t_s, a_z_mps2)``;
  ``on_baro(sample, climb_rate_mps=None)``; ``on_range(sample, R_e_q=None)``;
  ``on_camera_height(t_capture_s, h_m, var_m2)``; ``on_pad_observation(obs)``;
  ``initialise(t_s, z_m, dz_mps=0, b_baro_m=0, b_sonar_m=0)``;
  ``state -> HeightState | None``; ``predict(t_s)``; ``prefilter`` (counters).
  Each ``on_*`` returns a ``HeightOutcome`` (status, nis).
- Pure: ``height_step(x, P, dt, a_z, cfg)``, ``C_baro(variant, with_climb, n)``,
  ``C_sonar(variant, n)``, ``C_camera(variant, n)`` (n: the state size, 5 with w), ``height_update(x, P, y, C, R, gate)``,
  ``vertical_accel_from_imu(R_e_q, accel_q)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Literal

import numpy as np
from scipy.spatial.transform import Rotation

from config.loader import param
from estimation import kalman
from estimation.delayed import DelayedFusion
from estimation.measurements import BaroSample, PadObservation, RangeSample
from estimation.rotations import as_matrix
from estimation.sonar_prefilter import SonarPrefilter, SonarPrefilterConfig, SonarVerdict

G_MPS2 = 9.80665


@dataclass(frozen=True)
class HeightEstimatorConfig:
    variant: Literal["relative", "inertial"] = "relative"
    q_accel: float = param(0.2, min=1e-6, max=1e3, unit="m^2/s^3", doc="vertical acceleration input noise density")
    q_b_baro: float = param(0.01, min=0.0, max=10.0, unit="m^2/s", doc="barometer bias random walk (2.24)")
    q_b_sonar: float = param(
        0.02, min=0.0, max=10.0, unit="m^2/s", doc="sonar-to-pad offset random walk (deck edges, heave)"
    )
    sigma_baro_m: float = param(0.4, min=1e-3, max=50.0, unit="m")
    sigma_climb_mps: float = param(0.15, min=1e-3, max=10.0, unit="m/s", doc="autopilot climb-rate noise (3.23 row 2)")
    sigma_sonar_m: float = param(0.03, min=1e-3, max=5.0, unit="m")
    min_camera_sigma_m: float = param(0.01, min=0.0, max=1.0, unit="m")
    init_sigma_z_m: float = param(1.0, min=1e-3, max=100.0, unit="m")
    init_sigma_dz_mps: float = param(0.5, min=1e-3, max=20.0, unit="m/s")
    init_sigma_b_baro_m: float = param(3.0, min=1e-3, max=100.0, unit="m")
    init_sigma_b_sonar_m: float = param(0.5, min=1e-3, max=100.0, unit="m")
    q_deck_accel: float = param(
        0.0, min=0.0, max=100.0, unit="m^2/s^3",
        doc="relative variant: the pad's vertical acceleration noise density (a ship's heave); > 0 adds the "
            "pad's vertical velocity as a fifth state; 0 = the pad never moves vertically (the thesis's four)")
    init_sigma_deck_mps: float = param(0.5, min=1e-3, max=20.0, unit="m/s", doc="the pad's vertical velocity, at start")
    nis_gate_1dof: float = param(10.83, min=1.0, max=1e6, doc="chi-square gate, 1 dof (10.83 = 99.9 %)")
    nis_gate_2dof: float = param(13.82, min=1.0, max=1e6, doc="chi-square gate, 2 dof (13.82 = 99.9 %)")
    history_s: float = param(0.5, min=0.02, max=5.0, unit="s", doc="replay horizon for late camera heights")
    max_lead_s: float = param(
        0.25, min=0.0, max=5.0, unit="s",
        doc="refuse a measurement stamped more than this after the newest IMU sample (a bad clock would "
            "otherwise carry the filter ahead and freeze it: estimation/delayed.py)")
    capture_offsets: bool = True  # relative variant: first baro / new sonar level set b_baro / b_sonar
    sonar: SonarPrefilterConfig = field(default_factory=SonarPrefilterConfig)

    @property
    def n_states(self) -> int:
        if self.variant != "relative":
            return 3
        return 5 if self.q_deck_accel > 0.0 else 4


# --------------------------------------------------------------------------- pure


def _n(variant: str, n: int | None) -> int:
    return n if n is not None else (4 if variant == "relative" else 3)


def C_baro(variant: str, with_climb: bool, n: int | None = None) -> np.ndarray:
    """(3.23): [1 0 1 1] (and [0 1 0 0] with the climb rate); inertial: [1 0 1].

    With the pad's vertical velocity w (n = 5) the climb rate the autopilot reports is the vehicle's
    own, dz + w: [0 1 0 0 1]; the barometer row gets 0 for w (b_baro carries the pad's height)."""
    n = _n(variant, n)
    row = np.zeros((1, n))
    row[0, 0] = row[0, 2] = 1.0
    if variant == "relative":
        row[0, 3] = 1.0
    if not with_climb:
        return row
    climb = np.zeros((1, n))
    climb[0, 1] = 1.0
    if n == 5:
        climb[0, 4] = 1.0
    return np.vstack([row, climb])


def C_sonar(variant: str, n: int | None = None) -> np.ndarray:
    """(3.24): [1 0 0 1]; inertial variant: [1 0 0] (sonar is the reference).  The deck under the
    sonar heaves with the pad, so w does not enter."""
    row = np.zeros((1, _n(variant, n)))
    row[0, 0] = 1.0
    if variant == "relative":
        row[0, 3] = 1.0
    return row


def C_camera(variant: str, n: int | None = None) -> np.ndarray:
    """(3.25): [1 0 0 0]."""
    if variant != "relative":
        raise ValueError("camera height is only fused by the relative-stage height estimator")
    row = np.zeros((1, _n(variant, n)))
    row[0, 0] = 1.0
    return row


def vertical_accel_from_imu(R_e_q: Rotation | np.ndarray, accel_q_mps2: np.ndarray) -> float:
    """z component of (2.2) from the accelerometer: (R_Q^E f)_z - g (``R_e_q`` a Rotation or its matrix)."""
    return float((as_matrix(R_e_q) @ np.asarray(accel_q_mps2, dtype=float))[2] - G_MPS2)


def height_step(x: np.ndarray, P: np.ndarray, dt: float, a_z_mps2: float, cfg: HeightEstimatorConfig) -> tuple[np.ndarray, np.ndarray]:
    """z += dz dt + a dt^2/2, dz += a dt; biases random walks; with w: b_baro += w dt, w a random walk."""
    F, B, Q = _height_model(float(dt), x.shape[0], cfg)
    return kalman.predict(x, P, F, Q, B, np.array([float(a_z_mps2)]))


@lru_cache(maxsize=256)
def _height_model(dt: float, n: int, cfg: HeightEstimatorConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(F, B, Q) of :func:`height_step` for one dt; cached (read-only) because IMU periods repeat exactly."""
    F = np.eye(n)
    F[0, 1] = dt
    B = np.zeros((n, 1))
    B[0, 0] = 0.5 * dt * dt
    B[1, 0] = dt
    Q = np.zeros((n, n))
    Q[:2, :2] = kalman.cv_process_noise(dt, cfg.q_accel, 1)
    Q[2, 2] = cfg.q_b_baro * dt
    if n >= 4:
        Q[3, 3] = cfg.q_b_sonar * dt
    if n == 5:
        # The pad's vertical velocity w: z' = dz (above the pad), dz' = a_z - a_p, b_baro' = w (the
        # barometer's offset to the pad is the pad's height), w' = a_p, with a_p white at density q.
        # Q = q * integral of g g^T over the step, g(tau) = (-tau, -1, tau, 0, 1) (its response).
        F[2, 4] = dt
        q = cfg.q_deck_accel
        t2, t3 = dt * dt / 2.0, dt**3 / 3.0
        g = {(0, 0): t3, (0, 1): t2, (0, 2): -t3, (0, 4): -t2, (1, 1): dt, (1, 2): -t2, (1, 4): -dt,
             (2, 2): t3, (2, 4): t2, (4, 4): dt}
        for (i, j), v in g.items():
            Q[i, j] += q * v
            if i != j:
                Q[j, i] += q * v
    for a in (F, B, Q):
        a.setflags(write=False)
    return F, B, Q


def height_update(
    x: np.ndarray, P: np.ndarray, y: np.ndarray, C: np.ndarray, R: np.ndarray, gate: float | None
) -> kalman.UpdateResult:
    return kalman.update(x, P, y, C, R, gate)


# --------------------------------------------------------------------------- class


@dataclass(frozen=True, eq=False)
class HeightState:
    t_s: float
    z_m: float
    dz_mps: float
    b_baro_m: float
    b_sonar_m: float
    cov: np.ndarray
    v_deck_mps: float = 0.0  # the pad's vertical velocity (up), 0 when the filter does not carry it


@dataclass(frozen=True)
class HeightOutcome:
    status: str  # accepted | initialised | captured | rejected | too_old | too_new | invalid | prefiltered
    nis: float = float("nan")
    sonar: SonarVerdict | None = None

    @property
    def accepted(self) -> bool:
        return self.status in ("accepted", "initialised", "captured")


class HeightEstimator:
    """Stateful height filter (3.20)-(3.25) with delayed camera fusion."""

    def __init__(self, cfg: HeightEstimatorConfig | None = None) -> None:
        self.cfg = cfg or HeightEstimatorConfig()
        self._df = DelayedFusion(self._step, self.cfg.history_s, self.cfg.max_lead_s)
        self.prefilter = SonarPrefilter(self.cfg.sonar)
        self.n_rejected = 0
        self._baro_captured = False
        self._sonar_captured = False

    def _step(self, x, P, dt, u):
        return height_step(x, P, dt, 0.0 if u is None else u, self.cfg)

    @property
    def initialised(self) -> bool:
        return self._df.x is not None

    def initialise(self, t_s: float, z_m: float, dz_mps: float = 0.0, b_baro_m: float = 0.0, b_sonar_m: float = 0.0) -> None:
        """Seed the state (e.g. from the inertial-stage estimator at hand-over)."""
        x0 = np.array([z_m, dz_mps, b_baro_m, b_sonar_m, 0.0][: self.cfg.n_states], dtype=float)
        self._df.propagate(t_s, self._df.last_u)
        self._df.set_state(x0, self._P0())

    def _P0(self) -> np.ndarray:
        c = self.cfg
        d = [c.init_sigma_z_m, c.init_sigma_dz_mps, c.init_sigma_b_baro_m, c.init_sigma_b_sonar_m,
             c.init_sigma_deck_mps][: c.n_states]
        return np.diag(np.square(d))

    def propagate(self, t_s: float, a_z_mps2: float) -> None:
        a = float(a_z_mps2)
        if not math.isfinite(a):
            a = self._df.last_u if self._df.last_u is not None else 0.0
        self._df.propagate(t_s, a)

    def _fuse(self, t_s: float, y: np.ndarray, C: np.ndarray, R: np.ndarray, gate: float, init_z: float | None) -> HeightOutcome:
        if not (np.isfinite(y).all() and np.isfinite(R).all()):
            return HeightOutcome("invalid")
        cfg = self.cfg

        def upd(x, P):
            if x is None:
                if init_z is None:
                    return None, None, False, ("rejected", float("nan"))
                x0 = np.zeros(cfg.n_states)
                x0[0] = init_z
                return x0, self._P0(), True, ("initialised", float("nan"))
            res = height_update(x, P, y, C, R, gate)
            return res.x, res.P, res.accepted, ("accepted" if res.accepted else "rejected", res.nis)

        fs = self._df.fuse_at(t_s, upd)
        if fs.status in ("too_old", "too_new"):
            return HeightOutcome(fs.status)
        status, value = fs.info
        if status == "rejected":
            self.n_rejected += 1
        return HeightOutcome(status, value)

    def _capture(self, t_s: float, idx: int, value: "callable", sigma: float, keep_sum_with: int | None = None) -> HeightOutcome:
        """Set bias state ``idx`` to ``value(x)`` at ``t_s`` with variance sigma^2 (no fusion).

        ``keep_sum_with``: another bias whose sum with this one must not change
        (b_baro is measured relative to the sonar reference, so when b_sonar
        jumps, b_baro jumps back and the barometer's offset to the pad stays).
        """

        def upd(x, P):
            if x is None:
                return None, None, False, ("rejected", float("nan"))
            x2 = x.copy()
            x2[idx] = value(x)
            if keep_sum_with is not None:
                x2[keep_sum_with] -= x2[idx] - x[idx]
            P2 = P.copy()
            P2[idx, :] = 0.0
            P2[:, idx] = 0.0
            P2[idx, idx] = sigma**2
            return x2, P2, True, ("captured", float("nan"))

        fs = self._df.fuse_at(t_s, upd)
        if fs.status in ("too_old", "too_new"):
            return HeightOutcome(fs.status)
        return HeightOutcome(fs.info[0], fs.info[1])

    def on_baro(self, sample: BaroSample, climb_rate_mps: float | None = None) -> HeightOutcome:
        """Barometric altitude (2.24), optionally with the autopilot's climb rate (3.23 row 2).

        Relative variant: the first barometer reading after the filter was tied
        to the pad *captures* b_baro (= y - z - b_sonar) instead of being gated
        against a zero-mean prior — the pad may sit metres above the barometer's
        home (a deck, a roof) and must not lock the barometer out.
        """
        v = self.cfg.variant
        if (v == "relative" and self.cfg.capture_offsets and not self._baro_captured and self.initialised
                and np.isfinite(sample.alt_m)):
            self._baro_captured = True
            y0 = float(sample.alt_m)
            return self._capture(sample.t_s, 2, lambda x: y0 - x[0] - x[3], self.cfg.sigma_baro_m * 2.0)
        with_climb = climb_rate_mps is not None and np.isfinite(climb_rate_mps)
        C = C_baro(v, with_climb, self.cfg.n_states)
        if with_climb:
            y = np.array([sample.alt_m, climb_rate_mps], dtype=float)
            R = np.diag([self.cfg.sigma_baro_m**2, self.cfg.sigma_climb_mps**2])
            gate = self.cfg.nis_gate_2dof
        else:
            y = np.array([sample.alt_m], dtype=float)
            R = np.array([[self.cfg.sigma_baro_m**2]])
            gate = self.cfg.nis_gate_1dof
        return self._fuse(sample.t_s, y, C, R, gate, init_z=float(sample.alt_m))

    def expected_sonar_m(self, t_s: float) -> float | None:
        x, _ = self._df.peek(t_s)
        if x is None:
            return None
        return float((C_sonar(self.cfg.variant, self.cfg.n_states) @ x)[0])

    def on_range(self, sample: RangeSample, R_e_q: Rotation | np.ndarray | None = None) -> HeightOutcome:
        """Sonar (2.25) behind the 2.3.1 pre-filter; tilt-corrected with the attitude if given."""
        verdict = self.prefilter.check(sample, self.expected_sonar_m(sample.t_s))
        if not verdict.accepted:
            return HeightOutcome("prefiltered", sonar=verdict)
        d = float(verdict.distance_m)
        if R_e_q is not None:
            # The beam lies along body -z: vertical distance = d * cos(tilt) = d * R[2, 2].
            d *= float(np.clip(as_matrix(R_e_q)[2, 2], 0.0, 1.0))
        if self.cfg.variant == "relative" and self.cfg.capture_offsets and self.initialised and (
            not self._sonar_captured or verdict.reason == "confirmed"
        ):
            # A confirmed new sonar level means the surface under the vehicle changed
            # (beside / over the deck): b_sonar (3.22) jumps; capture it rather than gate it out.
            self._sonar_captured = True
            out = self._capture(sample.t_s, 3, lambda x: d - x[0], self.cfg.sigma_sonar_m * 3.0,
                                keep_sum_with=2 if self._baro_captured else None)
            return HeightOutcome(out.status, out.nis, verdict)
        out = self._fuse(
            sample.t_s, np.array([d]), C_sonar(self.cfg.variant, self.cfg.n_states), np.array([[self.cfg.sigma_sonar_m**2]]),
            self.cfg.nis_gate_1dof, init_z=d,
        )
        return HeightOutcome(out.status, out.nis, verdict)

    def on_camera_height(self, t_capture_s: float, h_m: float, var_m2: float) -> HeightOutcome:
        """Camera height above the pad (3.25), fused at its capture time."""
        if self.cfg.variant != "relative":
            return HeightOutcome("invalid")
        var = max(float(var_m2), 0.0) + self.cfg.min_camera_sigma_m**2
        return self._fuse(
            t_capture_s, np.array([float(h_m)]), C_camera("relative", self.cfg.n_states), np.array([[var]]),
            self.cfg.nis_gate_1dof, init_z=float(h_m),
        )

    def on_pad_observation(self, obs: PadObservation) -> HeightOutcome:
        """Height from a pad measurement: h = -z_r (the pad is below)."""
        p = np.asarray(obs.p_rel_q0_m, dtype=float)
        cov = np.asarray(obs.cov_q0_m2, dtype=float)
        return self.on_camera_height(obs.t_capture_s, -float(p[2]), float(cov[2, 2]))

    def _state(self, t, x, P) -> HeightState | None:
        if x is None:
            return None
        bs = float(x[3]) if x.shape[0] >= 4 else 0.0
        w = float(x[4]) if x.shape[0] == 5 else 0.0
        return HeightState(float(t), float(x[0]), float(x[1]), float(x[2]), bs, P.copy(), w)

    @property
    def state(self) -> HeightState | None:
        return self._state(self._df.t, self._df.x, self._df.P)

    def predict(self, t_s: float) -> HeightState | None:
        x, P = self._df.peek(t_s)
        return self._state(max(float(t_s), self._df.t or 0.0), x, P)
