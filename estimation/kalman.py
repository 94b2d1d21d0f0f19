"""Linear Kalman filter building blocks: pure functions, no state.

Every filter in ``estimation/`` is assembled from these so that the algebra
is written (and tested) once.

API summary
-----------
- ``predict(x, P, F, Q, B=None, u=None) -> (x, P)``: x' = F x + B u, P' = F P F^T + Q.
- ``update(x, P, z, H, R, gate=None) -> UpdateResult``: innovation, NIS and a
  Joseph-form covariance update (numerically safe for any gain, keeps P
  symmetric positive semi-definite).  With ``gate`` (a chi-square threshold)
  a measurement whose NIS exceeds it is *not* fused (``accepted`` False) and
  x, P are returned unchanged.
- ``nis(y, S) -> float``: normalised innovation squared y^T S^-1 y.
- ``chi2_threshold(dof, prob) -> float``: the gate value for a probability.
- ``chi2_band(dof, n, prob) -> (lo, hi)``: two-sided band for the *mean* NIS of
  n independent samples (for consistency tests and diagnostics).
- ``cv_transition(dt, dim) -> F`` and ``cv_process_noise(dt, q, dim) -> Q``:
  constant-velocity model with continuous white-noise acceleration of
  spectral density ``q`` (m^2/s^3); state order [pos(dim), vel(dim)].
- ``van_loan(A, G, Qc, dt) -> (F, Q)``: exact discretisation of
  x_dot = A x + G w, E[w w^T] = Qc delta(t), by Van Loan's matrix exponential.
- ``symmetrise(P)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm
from scipy.stats import chi2


@dataclass(frozen=True, eq=False)
class UpdateResult:
    """Outcome of one measurement update."""

    x: np.ndarray
    P: np.ndarray
    y: np.ndarray  # innovation z - H x (prior)
    S: np.ndarray  # innovation covariance H P H^T + R
    nis: float
    accepted: bool


def symmetrise(P: np.ndarray) -> np.ndarray:
    """Remove the asymmetry round-off accumulates in P."""
    return 0.5 * (P + P.T)


def predict(
    x: np.ndarray,
    P: np.ndarray,
    F: np.ndarray,
    Q: np.ndarray,
    B: np.ndarray | None = None,
    u: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Time update x' = F x + B u, P' = F P F^T + Q."""
    x_new = F @ x
    if B is not None and u is not None:
        x_new = x_new + B @ u
    P_new = symmetrise(F @ P @ F.T + Q)
    return x_new, P_new


def nis(y: np.ndarray, S: np.ndarray) -> float:
    """Normalised innovation squared, y^T S^-1 y (chi-square with len(y) dof if consistent)."""
    y = np.atleast_1d(y)
    return float(y @ np.linalg.solve(np.atleast_2d(S), y))


def update(
    x: np.ndarray,
    P: np.ndarray,
    z: np.ndarray,
    H: np.ndarray,
    R: np.ndarray,
    gate: float | None = None,
) -> UpdateResult:
    """Measurement update with Joseph-form covariance.

    P+ = (I - K H) P (I - K H)^T + K R K^T stays symmetric positive
    semi-definite even when K is not the optimal gain (round-off, clipped
    gains), which the short form (I - K H) P does not guarantee.

    A non-finite measurement or a singular innovation covariance is refused
    (``accepted`` False, state unchanged) rather than poisoning the state.
    """
    z = np.asarray(z, dtype=float).reshape(-1)
    H = H if getattr(H, "ndim", 0) == 2 else np.atleast_2d(H)
    R = R if getattr(R, "ndim", 0) == 2 else np.atleast_2d(R)
    y = z - H @ x
    HP = H @ P
    S = symmetrise(HP @ H.T + R)
    if not (np.isfinite(z).all() and np.isfinite(S).all()):
        return UpdateResult(x, P, y, S, float("inf"), False)
    # S^-1 y and K = P H^T S^-1 (= (S^-1 H P)^T, S symmetric) from one solve, no explicit inverse;
    # a scalar measurement (the height filter's baro / sonar / camera) is a division.
    if S.shape == (1, 1):
        s = float(S[0, 0])
        if s == 0.0:
            return UpdateResult(x, P, y, S, float("inf"), False)
        Sinv_y, SinvHP = y / s, HP / s
    else:
        try:
            sol = np.linalg.solve(S, np.column_stack((y, HP)))
        except np.linalg.LinAlgError:
            return UpdateResult(x, P, y, S, float("inf"), False)
        Sinv_y, SinvHP = sol[:, 0], sol[:, 1:]
    value = float(y @ Sinv_y)
    if gate is not None and not value <= gate:
        return UpdateResult(x, P, y, S, value, False)
    K = SinvHP.T
    x_new = x + K @ y
    I_KH = np.eye(P.shape[0]) - K @ H
    P_new = symmetrise(I_KH @ P @ I_KH.T + K @ R @ K.T)
    return UpdateResult(x_new, P_new, y, S, value, True)


def chi2_threshold(dof: int, prob: float = 0.997) -> float:
    """Gate value g with P(chi2_dof <= g) = prob."""
    if dof < 1 or not 0.0 < prob < 1.0:
        raise ValueError(f"chi2_threshold: need dof >= 1 and 0 < prob < 1, got {dof}, {prob}")
    return float(chi2.ppf(prob, dof))


def chi2_band(dof: int, n: int, prob: float = 0.95) -> tuple[float, float]:
    """Two-sided ``prob`` band for the mean of n independent chi2_dof NIS values.

    n * mean ~ chi2(n * dof) (Bar-Shalom, Li, Kirubarajan, 5.4.2).
    """
    lo = chi2.ppf((1.0 - prob) / 2.0, n * dof) / n
    hi = chi2.ppf((1.0 + prob) / 2.0, n * dof) / n
    return float(lo), float(hi)


def cv_transition(dt: float, dim: int = 1) -> np.ndarray:
    """F for a constant-velocity model (2.17) discretised over dt; state [pos(dim), vel(dim)]."""
    # Written entry by entry: np.block costs ~20 us a call and the filters build F at IMU rate.
    F = np.eye(2 * dim)
    for i in range(dim):
        F[i, dim + i] = dt
    return F


def cv_input(dt: float, dim: int = 1) -> np.ndarray:
    """B mapping a constant acceleration over dt into [pos, vel]."""
    B = np.zeros((2 * dim, dim))
    h = 0.5 * dt * dt
    for i in range(dim):
        B[i, i] = h
        B[dim + i, i] = dt
    return B


def cv_process_noise(dt: float, q: float | np.ndarray, dim: int = 1) -> np.ndarray:
    """Q of continuous white-noise acceleration (spectral density q, m^2/s^3) over dt.

    Per axis [[dt^3/3, dt^2/2], [dt^2/2, dt]] * q — the exact discretisation
    (Van Loan) of the model (2.17) with D_r a white acceleration.  ``q`` may be
    a scalar or one value per axis.
    """
    if isinstance(q, (int, float)):  # (np.float64 is a float) the filters' usual call: no array round trip
        qv = [float(q)] * dim
    else:
        qa = np.asarray(q, dtype=float)
        qv = (qa if qa.shape == (dim,) else np.broadcast_to(qa, (dim,))).tolist()
    # The same products as [[dt^3/3 Qd, dt^2/2 Qd], [dt^2/2 Qd, dt Qd]] with Qd = diag(q), filled
    # entry by entry on floats (np.block, then fancy indexing, were the estimators' largest cost:
    # in real time every step has a new dt, so no cache of Q hits).
    Q = np.zeros((2 * dim, 2 * dim))
    a, b = dt**3 / 3.0, dt**2 / 2.0
    for i, qi in enumerate(qv):
        c = b * qi
        Q[i, i] = a * qi
        Q[i, dim + i] = c
        Q[dim + i, i] = c
        Q[dim + i, dim + i] = dt * qi
    return Q


def van_loan(
    A: np.ndarray, G: np.ndarray, Qc: np.ndarray, dt: float
) -> tuple[np.ndarray, np.ndarray]:
    """Exact (F, Q) for x_dot = A x + G w, w white with spectral density Qc.

    Van Loan (1978): exponentiate [[-A, G Qc G^T], [0, A^T]] dt; the lower
    right block is F^T and F times the upper right block is Q.
    """
    A = np.atleast_2d(A)
    n = A.shape[0]
    GQG = G @ np.atleast_2d(Qc) @ G.T
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n] = -A
    M[:n, n:] = GQG
    M[n:, n:] = A.T
    E = expm(M * dt)
    F = E[n:, n:].T
    Q = symmetrise(F @ E[:n, n:])
    return F, Q
