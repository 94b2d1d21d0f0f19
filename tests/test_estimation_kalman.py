"""Kalman building blocks against closed-form answers."""

import numpy as np
import pytest

from estimation import kalman
from estimation.relative import RelativeEstimatorConfig, _process_noise


def test_scalar_update_matches_closed_form():
    x = np.array([1.0])
    P = np.array([[4.0]])
    res = kalman.update(x, P, np.array([3.0]), np.array([[1.0]]), np.array([[1.0]]))
    # K = 4 / 5; x = 1 + 0.8 * 2; P = (1 - 0.8) * 4
    assert res.accepted
    assert res.x[0] == pytest.approx(2.6)
    assert res.P[0, 0] == pytest.approx(0.8)
    assert res.nis == pytest.approx(4.0 / 5.0)


def test_joseph_equals_short_form_for_optimal_gain():
    rng = np.random.default_rng(1)
    A = rng.normal(size=(4, 4))
    P = A @ A.T + np.eye(4)
    H = rng.normal(size=(2, 4))
    R = np.diag([0.3, 0.5])
    x = rng.normal(size=4)
    z = rng.normal(size=2)
    res = kalman.update(x, P, z, H, R)
    S = H @ P @ H.T + R
    K = P @ H.T @ np.linalg.inv(S)
    assert np.allclose(res.x, x + K @ (z - H @ x))
    assert np.allclose(res.P, (np.eye(4) - K @ H) @ P)
    assert np.allclose(res.P, res.P.T)


def test_gate_rejects_outlier_and_leaves_state():
    x = np.zeros(2)
    P = np.eye(2) * 0.01
    H = np.array([[1.0, 0.0]])
    res = kalman.update(x, P, np.array([5.0]), H, np.array([[0.01]]), gate=kalman.chi2_threshold(1, 0.999))
    assert not res.accepted
    assert res.nis > 100
    assert res.x is x and res.P is P


def test_non_finite_measurement_refused():
    res = kalman.update(np.zeros(1), np.eye(1), np.array([np.nan]), np.eye(1), np.eye(1))
    assert not res.accepted and np.all(res.x == 0)


def test_predict_with_input():
    F = kalman.cv_transition(0.5, 1)
    B = kalman.cv_input(0.5, 1)
    x, P = kalman.predict(np.array([1.0, 2.0]), np.zeros((2, 2)), F, np.zeros((2, 2)), B, np.array([4.0]))
    # p = 1 + 2*0.5 + 0.5*4*0.25, v = 2 + 4*0.5
    assert np.allclose(x, [2.5, 4.0])


@pytest.mark.parametrize("dt", [0.01, 0.05, 0.3])
def test_cv_process_noise_equals_van_loan(dt):
    q = np.array([0.7, 1.3])
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [np.zeros((2, 2)), np.zeros((2, 2))]])
    G = np.vstack([np.zeros((2, 2)), np.eye(2)])
    F, Q = kalman.van_loan(A, G, np.diag(q), dt)
    assert np.allclose(F, kalman.cv_transition(dt, 2))
    assert np.allclose(Q, kalman.cv_process_noise(dt, q, 2), rtol=1e-9, atol=1e-14)


@pytest.mark.parametrize("dim", [1, 2, 3])
@pytest.mark.parametrize("dt", [0.0, 0.004, 0.02, 0.3, 1.7])
def test_cv_matrices_equal_the_block_formulas_exactly(dt, dim):
    # The element-wise builders must give the very numbers of the textbook block forms
    # (same products, so bit-for-bit), for a scalar q and a per-axis q.
    I, Z = np.eye(dim), np.zeros((dim, dim))
    assert np.array_equal(kalman.cv_transition(dt, dim), np.block([[I, dt * I], [Z, I]]))
    assert np.array_equal(kalman.cv_input(dt, dim), np.vstack([0.5 * dt * dt * I, dt * I]))
    for q in (0.37, np.linspace(0.1, 2.3, dim)):
        Qd = np.diag(np.broadcast_to(np.asarray(q, float), (dim,)))
        ref = np.block([[dt**3 / 3.0 * Qd, dt**2 / 2.0 * Qd], [dt**2 / 2.0 * Qd, dt * Qd]])
        assert np.array_equal(kalman.cv_process_noise(dt, q, dim), ref)


@pytest.mark.parametrize("dt", [0.01, 0.2])
def test_relative_bias_process_noise_equals_van_loan(dt):
    cfg = RelativeEstimatorConfig(q_accel_xy=0.4, q_accel_z=0.1, q_bias=0.03, estimate_accel_bias=True)
    I3, Z3 = np.eye(3), np.zeros((3, 3))
    A = np.block([[Z3, I3, Z3], [Z3, Z3, I3], [Z3, Z3, Z3]])
    Qc = np.diag([0, 0, 0, 0.4, 0.4, 0.1, 0.03, 0.03, 0.03])
    F, Q = kalman.van_loan(A, np.eye(9), Qc, dt)
    assert np.allclose(Q, _process_noise(dt, cfg), rtol=1e-9, atol=1e-15)


def test_chi2_helpers():
    assert kalman.chi2_threshold(3, 0.999) == pytest.approx(16.266, abs=1e-3)
    lo, hi = kalman.chi2_band(3, 100, 0.95)
    assert lo < 3.0 < hi and hi - lo < 1.0
    with pytest.raises(ValueError):
        kalman.chi2_threshold(0, 0.5)


def _reference_update(x, P, z, H, R, gate=None):
    """The textbook form the fast update replaced: two solves, atleast_* on every input."""
    z = np.atleast_1d(np.asarray(z, dtype=float))
    H, R = np.atleast_2d(H), np.atleast_2d(R)
    y = z - H @ x
    S = kalman.symmetrise(H @ P @ H.T + R)
    value = float(y @ np.linalg.solve(S, y))
    if gate is not None and not value <= gate:
        return x, P, value, False
    K = np.linalg.solve(S, H @ P).T
    I_KH = np.eye(P.shape[0]) - K @ H
    return x + K @ y, kalman.symmetrise(I_KH @ P @ I_KH.T + K @ R @ K.T), value, True


@pytest.mark.parametrize("n,m", [(2, 1), (4, 1), (4, 2), (6, 3), (9, 3), (6, 6)])
def test_update_equals_the_two_solve_reference(n, m):
    rng = np.random.default_rng(10 * n + m)
    for _ in range(30):
        A = rng.normal(size=(n, n))
        P = A @ A.T + 0.1 * np.eye(n)
        x = rng.normal(size=n)
        H = rng.normal(size=(m, n))
        B = rng.normal(size=(m, m))
        R = B @ B.T + 0.05 * np.eye(m)
        z = H @ x + rng.normal(size=m) * 3.0
        gate = float(rng.uniform(0.5, 20.0))
        xr, Pr, vr, okr = _reference_update(x, P, z, H, R, gate)
        res = kalman.update(x, P, z, H, R, gate)
        assert res.accepted == okr
        assert res.nis == pytest.approx(vr, rel=1e-12, abs=1e-12)
        assert np.allclose(res.x, xr, rtol=1e-12, atol=1e-12) and np.allclose(res.P, Pr, rtol=1e-10, atol=1e-12)


def test_update_refuses_a_singular_scalar_innovation():
    res = kalman.update(np.zeros(2), np.zeros((2, 2)), np.array([1.0]), np.array([[1.0, 0.0]]), np.array([[0.0]]))
    assert not res.accepted and res.nis == float("inf")
    res = kalman.update(np.zeros(2), np.zeros((2, 2)), np.array([1.0, 2.0]), np.eye(2), np.zeros((2, 2)))
    assert not res.accepted and res.nis == float("inf")


def test_rotation_helpers_equal_scipy():
    from scipy.spatial.transform import Rotation

    from estimation.rotations import as_matrix, quat_to_matrix, rotation_from_euler_zyx, yaw_from_matrix

    rng = np.random.default_rng(3)
    for _ in range(200):
        ypr = rng.uniform([-np.pi, -1.5, -np.pi], [np.pi, 1.5, np.pi])
        ref = Rotation.from_euler("ZYX", ypr)
        got = rotation_from_euler_zyx(*ypr)
        assert np.allclose(got.as_matrix(), ref.as_matrix(), rtol=0, atol=1e-15)
        q = rng.normal(size=4) * rng.uniform(0.2, 5.0)  # not unit: normalised as from_quat does
        assert np.allclose(quat_to_matrix(q), Rotation.from_quat(q).as_matrix(), rtol=0, atol=1e-15)
        M = ref.as_matrix()
        assert as_matrix(M) is M and np.array_equal(as_matrix(ref), M)
        assert yaw_from_matrix(M) == pytest.approx(ref.as_euler("ZYX")[0], abs=1e-12)


# dt / tau_s <= 4: beyond, van_loan's matrix exponential (of exp(+dt / tau_s) terms) loses the digits
@pytest.mark.parametrize("dt, tau_s", [(1e-4, 2.0), (0.0137, 2.0), (0.2, 2.0), (1.5, 2.0), (1e-4, 0.05),
                                       (0.0137, 0.05), (0.2, 0.05)])
def test_singer_model_with_time_offset_equals_van_loan(dt, tau_s):
    """The relative filter's Singer (F, Q) (3.15 with a manoeuvring target, issue 11), built per step
    from one shared manoeuvre term: equal to the exact discretisation of the continuous model, per
    axis [p, v, a] with its own white relative acceleration, tau a random walk, nothing coupled."""
    from estimation.relative import _model

    cfg = RelativeEstimatorConfig(q_accel_xy=0.4, q_accel_z=0.1, target_model="singer", singer_sigma_mps2=1.5,
                                  singer_tau_s=tau_s, estimate_time_offset=True, q_time_offset=1e-6)
    F, B, Q = _model(dt, cfg)
    alpha = 1.0 / tau_s
    A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, -alpha]])
    for i, q_white in enumerate((0.4, 0.4, 0.1)):
        Qc = np.diag([0.0, q_white, 2.0 * 1.5**2 * alpha])
        Fa, Qa = kalman.van_loan(A, np.eye(3), Qc, dt)
        idx = np.ix_([i, 3 + i, 6 + i], [i, 3 + i, 6 + i])
        assert np.allclose(F[idx], Fa, rtol=1e-9, atol=1e-15)
        assert np.allclose(Q[idx], Qa, rtol=1e-8, atol=1e-18)
    Fz, Qz = F.copy(), Q.copy()
    for i in range(3):
        Fz[np.ix_([i, 3 + i, 6 + i], [i, 3 + i, 6 + i])] = 0.0
        Qz[np.ix_([i, 3 + i, 6 + i], [i, 3 + i, 6 + i])] = 0.0
    assert Fz[9, 9] == 1.0 and Qz[9, 9] == pytest.approx(1e-6 * dt, rel=1e-12)
    Fz[9, 9] = Qz[9, 9] = 0.0
    assert not Fz.any() and not Qz.any()  # no coupling between axes or with tau
    assert np.array_equal(B[:6], kalman.cv_input(dt, 3)) and not B[6:].any()
