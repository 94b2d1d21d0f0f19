"""Relative estimator (3.15): consistency, delayed fusion by replay, yaw handling, gating, loss."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from estimation import kalman
from estimation.measurements import PadObservation
from estimation.relative import (
    RelativeEstimator,
    RelativeEstimatorConfig,
    relative_initial_state,
    relative_step,
    relative_update,
    vehicle_accel_q0_from_imu,
    vehicle_accel_q0_from_thrust,
    yaw_of,
    yaw_rate_from_body_rates,
)

SIG = 0.03
RCOV = np.eye(3) * SIG**2


def obs(t, p, cov=RCOV):
    return PadObservation(t_capture_s=t, p_rel_q0_m=np.asarray(p, float), cov_q0_m2=cov, R_q0_m=Rotation.identity())


def _Rz(a):
    return Rotation.from_euler("z", a).as_matrix()


# ----------------------------------------------------------------- consistency


@pytest.mark.parametrize("bias", [False, True])
def test_mean_nis_inside_95pct_band_over_200_runs(bias):
    """Linear case with the filter's own model: NIS must be chi-square(3)."""
    cfg = RelativeEstimatorConfig(
        estimate_accel_bias=bias, q_accel_xy=0.5, q_accel_z=0.2, q_bias=0.05, min_meas_sigma_m=0.0,
        nis_gate=1e6,
    )
    n = cfg.n_states
    dt, sub, K, runs = 0.02, 2, 30, 200
    nis = np.zeros((runs, K))
    for seed in range(runs):
        rng = np.random.default_rng(seed)
        v0 = rng.normal(size=3)
        x_true = np.zeros(n)
        x_true[:3] = rng.normal(size=3) * 2
        x_true[3:6] = v0 + rng.normal(size=3) * cfg.init_vel_sigma_mps
        if bias:
            x_true[6:9] = rng.normal(size=3) * cfg.init_bias_sigma_mps2
        z = x_true[:3] + rng.normal(size=3) * SIG
        x, P = relative_initial_state(z, RCOV, v0, cfg)
        for k in range(K):
            for _ in range(sub):
                a = rng.normal(size=3)
                r = rng.normal() * 0.3
                # Truth: the same discrete model with a drawn process-noise sample.
                x_mean, Qd = relative_step(x_true, np.zeros((n, n)), dt, a, r, cfg)
                # The rotation is applied after the noise in the model: Q is rotated with it.
                x_true = x_mean + np.linalg.cholesky(Qd + 1e-15 * np.eye(n)) @ rng.normal(size=n)
                x, P = relative_step(x, P, dt, a, r, cfg)
            z = x_true[:3] + rng.normal(size=3) * SIG
            res = relative_update(x, P, z, RCOV, None)
            nis[seed, k] = res.nis
            x, P = res.x, res.P
    lo, hi = kalman.chi2_band(3, nis.size, 0.95)
    assert lo <= nis.mean() <= hi, (nis.mean(), lo, hi)
    # Per-step ensemble means (200 runs each) inside their band most of the time.
    lo_k, hi_k = kalman.chi2_band(3, runs, 0.95)
    inside = np.mean((nis.mean(axis=0) >= lo_k) & (nis.mean(axis=0) <= hi_k))
    assert inside >= 0.85


# ----------------------------------------------------------------- delayed fusion


def _inputs(rng, n):
    return [(rng.normal(size=3) * 0.5, rng.normal() * 0.2) for _ in range(n)]


def test_class_matches_pure_functions_on_time():
    cfg = RelativeEstimatorConfig()
    rng = np.random.default_rng(3)
    est = RelativeEstimator(cfg)
    dt = 0.02
    ins = _inputs(rng, 30)
    est.propagate(0.0, *ins[0])
    out = est.on_observation(obs(0.0, [1.0, 2.0, -5.0]), v_rel_init_q0_mps=np.array([0.1, 0.0, 0.0]))
    assert out.status == "initialised"
    x, P = relative_initial_state(np.array([1.0, 2.0, -5.0]), RCOV + np.eye(3) * cfg.min_meas_sigma_m**2,
                                  np.array([0.1, 0.0, 0.0]), cfg)
    Rm = RCOV + np.eye(3) * cfg.min_meas_sigma_m**2
    for k in range(1, 30):
        a, r = ins[k]
        est.propagate(k * dt, a, r)
        x, P = relative_step(x, P, dt, a, r, cfg)
        if k % 5 == 0:
            z = x[:3] + rng.normal(size=3) * SIG
            o = est.on_observation(obs(k * dt, z))
            assert o.status == "accepted" and o.replayed_steps == 0
            res = relative_update(x, P, z, Rm, cfg.nis_gate)
            x, P = res.x, res.P
    st = est.state
    assert np.allclose(st.p_rel_q0_m, x[:3]) and np.allclose(st.v_rel_q0_mps, x[3:6])
    assert np.allclose(st.cov, P)


@pytest.mark.parametrize("lag_steps, frac", [(1, 0.0), (4, 0.0), (7, 0.37), (20, 0.5)])
def test_late_measurement_equals_in_order_fusion_at_capture_time(lag_steps, frac):
    """Fusing at capture time by replay == an in-order filter that fused it then."""
    cfg = RelativeEstimatorConfig(history_s=0.5, nis_gate=1e6)
    rng = np.random.default_rng(5)
    dt = 0.02
    ins = _inputs(rng, 60)
    meas_steps = [10, 15, 22, 30]
    zs = {m: rng.normal(size=3) + np.array([0, 0, -4.0]) for m in meas_steps}

    in_order = RelativeEstimator(cfg)
    late = RelativeEstimator(cfg)
    for e in (in_order, late):
        e.propagate(0.0, *ins[0])
        e.on_observation(obs(0.0, [0.5, -0.5, -4.0]))
    pending = []
    for k in range(1, 60):
        t_prev, t = (k - 1) * dt, k * dt
        a, r = ins[k]
        # in-order: if a capture happens inside this interval, stop there, fuse, continue.
        caps = [m for m in meas_steps if m == k]
        for m in caps:
            tc = t_prev + frac * dt if frac else t
            in_order.propagate(tc, a, r)
            in_order.on_observation(obs(tc, zs[m]))
            pending.append((k + lag_steps, tc, zs[m]))
        in_order.propagate(t, a, r)
        late.propagate(t, a, r)
        for item in [p for p in pending if p[0] == k]:
            out = late.on_observation(obs(item[1], item[2]))
            assert out.accepted
            assert out.replayed_steps >= lag_steps
            pending.remove(item)
    assert np.allclose(late.state.p_rel_q0_m, in_order.state.p_rel_q0_m, atol=1e-10)
    assert np.allclose(late.state.v_rel_q0_mps, in_order.state.v_rel_q0_mps, atol=1e-10)
    assert np.allclose(late.state.cov, in_order.state.cov, atol=1e-12)


def test_delayed_fusion_beats_fusing_late_measurement_as_current():
    """A target at 5 m/s seen with 150 ms latency: replay removes the ~0.75 m lag error."""
    cfg = RelativeEstimatorConfig(estimate_accel_bias=False, history_s=0.5, nis_gate=1e6)
    v = np.array([5.0, 0.0, 0.0])
    p0 = np.array([1.0, 0.0, -5.0])
    dt, lag = 0.01, 15
    good, naive = RelativeEstimator(cfg), RelativeEstimator(cfg)
    rng = np.random.default_rng(0)
    errs_good, errs_naive = [], []
    for k in range(0, 400):
        t = k * dt
        for e in (good, naive):
            e.propagate(t, np.zeros(3), 0.0)
        if k % 5 == 0 and k >= lag:
            tc = t - lag * dt
            z = p0 + v * tc + rng.normal(size=3) * SIG
            good.on_observation(PadObservation(tc, z, RCOV, Rotation.identity()), v_rel_init_q0_mps=v)
            naive.on_observation(PadObservation(t, z, RCOV, Rotation.identity()), v_rel_init_q0_mps=v)
        if k > 200:
            truth = p0 + v * t
            errs_good.append(np.linalg.norm(good.state.p_rel_q0_m - truth))
            errs_naive.append(np.linalg.norm(naive.state.p_rel_q0_m - truth))
    assert np.mean(errs_good) < 0.1
    assert np.mean(errs_naive) > 0.5


def test_measurement_older_than_horizon_is_refused_and_state_kept():
    est = RelativeEstimator(RelativeEstimatorConfig(history_s=0.2))
    est.propagate(0.0, np.zeros(3), 0.0)
    est.on_observation(obs(0.0, [0, 0, -3.0]))
    for k in range(1, 50):
        est.propagate(k * 0.02, np.zeros(3), 0.0)
    before = est.state
    out = est.on_observation(obs(0.5, [0, 0, -3.0]))
    assert out.status == "too_old" and est.n_too_old == 1
    assert np.array_equal(est.state.p_rel_q0_m, before.p_rel_q0_m)


def test_measurement_ahead_of_filter_time_propagates_first():
    est = RelativeEstimator(RelativeEstimatorConfig(estimate_accel_bias=False))
    est.propagate(0.0, np.zeros(3), 0.0)
    est.on_observation(obs(0.0, [0, 0, -3.0]), v_rel_init_q0_mps=np.array([1.0, 0, 0]))
    # within max_lead_s (0.25 s) of the newest IMU sample: propagated to the stamp, then fused
    est.on_observation(obs(0.2, [0.2, 0, -3.0]))
    assert est.t_s == pytest.approx(0.2)
    assert est.state.p_rel_q0_m[0] == pytest.approx(0.2, abs=0.01)
    # further ahead than that: refused (tests/test_estimation_delayed.py), the filter stays put
    assert est.on_observation(obs(0.5, [0.5, 0, -3.0])).status == "too_new" and est.t_s == pytest.approx(0.2)


def test_initialisation_from_late_first_measurement_is_replayed_to_now():
    cfg = RelativeEstimatorConfig(estimate_accel_bias=False, init_vel_sigma_mps=1e-3)
    est = RelativeEstimator(cfg)
    for k in range(0, 11):
        est.propagate(k * 0.02, np.zeros(3), 0.0)
    out = est.on_observation(obs(0.1, [1.0, 0, -3.0]), v_rel_init_q0_mps=np.array([2.0, 0, 0]))
    assert out.status == "initialised"
    # 0.1 s at 2 m/s after the capture.
    assert est.state.p_rel_q0_m[0] == pytest.approx(1.2, abs=1e-9)


# ----------------------------------------------------------------- yaw, inputs


def test_yaw_rotation_of_stationary_target_and_moving_target():
    cfg = RelativeEstimatorConfig(estimate_accel_bias=False, q_accel_xy=1e-6, q_accel_z=1e-6)
    est = RelativeEstimator(cfg)
    v_e = np.array([1.0, 0.5, 0.0])  # target velocity in E; vehicle hovers at the origin
    p0 = np.array([2.0, 0.0, -4.0])
    est.propagate(0.0, np.zeros(3), 0.0)
    est.on_observation(obs(0.0, p0), v_rel_init_q0_mps=v_e)
    rate = np.pi / 2 / 2.0  # 90 deg in 2 s
    dt = 0.001
    for k in range(1, 2001):
        est.propagate(k * dt, np.zeros(3), rate)
    psi = rate * 2.0
    R_q0_e = _Rz(-psi)
    assert np.allclose(est.state.p_rel_q0_m, R_q0_e @ (p0 + v_e * 2.0), atol=2e-3)
    assert np.allclose(est.state.v_rel_q0_mps, R_q0_e @ v_e, atol=2e-3)


def test_vehicle_acceleration_input_moves_relative_state_oppositely():
    est = RelativeEstimator(RelativeEstimatorConfig(estimate_accel_bias=False))
    est.propagate(0.0, np.zeros(3), 0.0)
    est.on_observation(obs(0.0, [0, 0, -3.0]), v_rel_init_q0_mps=np.zeros(3))
    est.propagate(1.0, np.array([1.0, 0, 0]), 0.0)
    assert est.state.v_rel_q0_mps[0] == pytest.approx(-1.0)
    assert est.state.p_rel_q0_m[0] == pytest.approx(-0.5)


def test_accel_helpers():
    g = 9.80665
    R = Rotation.from_euler("ZYX", [0.7, 0.1, -0.05])
    # Specific force of pure thrust balancing gravity vertically -> zero acceleration.
    f_q = R.inv().apply([0, 0, g])
    assert np.allclose(vehicle_accel_q0_from_imu(R, f_q), 0, atol=1e-12)
    # Level hover thrust = m g -> zero; tilt by pitch forward gives +x acceleration in Q0.
    assert np.allclose(vehicle_accel_q0_from_thrust(Rotation.identity(), 2 * g, 2.0, np.ones(3) * 0.1, np.zeros(3)), 0)
    Rp = Rotation.from_euler("ZYX", [1.0, 0.2, 0.0])
    a = vehicle_accel_q0_from_thrust(Rp, 2 * g / np.cos(0.2), 2.0, np.zeros(3), np.zeros(3))
    assert a[0] > 0 and abs(a[1]) < 1e-12 and abs(a[2]) < 1e-9
    # Drag opposes motion relative to the air.
    a_drag = vehicle_accel_q0_from_thrust(Rotation.identity(), 2 * g, 2.0, np.ones(3) * 0.2, np.array([3.0, 0, 0]))
    assert a_drag[0] < 0
    assert yaw_of(R) == pytest.approx(0.7)


def test_yaw_rate_from_body_rates_matches_finite_difference():
    R = Rotation.from_euler("ZYX", [0.3, 0.25, -0.4])
    w_q = np.array([0.2, -0.3, 0.5])
    h = 1e-6
    R2 = R * Rotation.from_rotvec(w_q * h)
    fd = (yaw_of(R2) - yaw_of(R)) / h
    assert yaw_rate_from_body_rates(R, w_q) == pytest.approx(fd, rel=1e-4)


# ----------------------------------------------------------------- gating, loss, bad input


def test_gating_rejects_outlier_then_reinitialises_after_repeated_rejections():
    cfg = RelativeEstimatorConfig(reinit_after_rejections=3, estimate_accel_bias=False)
    est = RelativeEstimator(cfg)
    est.propagate(0.0, np.zeros(3), 0.0)
    est.on_observation(obs(0.0, [0, 0, -3.0]))
    for k in range(1, 20):
        est.propagate(k * 0.05, np.zeros(3), 0.0)
        est.on_observation(obs(k * 0.05, [0, 0, -3.0]))
    est.propagate(1.0, np.zeros(3), 0.0)
    o1 = est.on_observation(obs(1.0, [3.0, 0, -3.0]))
    assert o1.status == "rejected" and o1.nis > cfg.nis_gate
    assert abs(est.state.p_rel_q0_m[0]) < 0.01
    est.on_observation(obs(1.0, [3.0, 0, -3.0]))
    o3 = est.on_observation(obs(1.0, [3.0, 0, -3.0]))
    assert o3.status == "reinitialised"
    assert est.state.p_rel_q0_m[0] == pytest.approx(3.0, abs=0.05)
    assert est.n_rejected == 2


def test_lost_after_timeout_without_accepted_measurements():
    est = RelativeEstimator(RelativeEstimatorConfig(lost_timeout_s=0.5))
    assert est.is_lost(0.0)
    est.propagate(0.0, np.zeros(3), 0.0)
    est.on_observation(obs(0.0, [0, 0, -3.0]))
    assert not est.is_lost(0.4)
    est.propagate(0.6, np.zeros(3), 0.0)
    assert est.is_lost()
    assert est.predict(0.8) is not None  # still predicts for the blind descent


def test_bad_inputs_are_refused_not_fused():
    est = RelativeEstimator()
    est.propagate(0.0, np.zeros(3), 0.0)
    assert est.on_observation(obs(0.0, [np.nan, 0, -3])).status == "invalid"
    assert est.on_observation(obs(0.0, [0, 0, -3], cov=-np.eye(3))).status == "invalid"
    est.on_observation(obs(0.0, [0, 0, -3.0]))
    est.propagate(0.1, np.array([np.nan, 0, 0]), 0.0)  # corrupt IMU -> last input held
    assert np.all(np.isfinite(est.state.p_rel_q0_m))


def test_predict_has_no_side_effects():
    est = RelativeEstimator(RelativeEstimatorConfig(estimate_accel_bias=False))
    est.propagate(0.0, np.zeros(3), 0.0)
    est.on_observation(obs(0.0, [0, 0, -3.0]), v_rel_init_q0_mps=np.array([1.0, 0, 0]))
    p = est.predict(0.5)
    assert p.p_rel_q0_m[0] == pytest.approx(0.5)
    assert est.state.p_rel_q0_m[0] == pytest.approx(0.0)


@pytest.mark.parametrize("n", [6, 9])
def test_block_rotation_equals_the_full_transform(n):
    from estimation.relative import _Rz, rotate_state_blocks

    rng = np.random.default_rng(n)
    for _ in range(20):
        A = rng.normal(size=(n, n))
        P = A @ A.T
        x = rng.normal(size=n)
        Rm = _Rz(float(rng.uniform(-0.5, 0.5)))
        T = np.kron(np.eye(n // 3), Rm)
        x2, P2 = rotate_state_blocks(x, P, Rm)
        assert np.allclose(x2, T @ x, rtol=0, atol=1e-13)
        assert np.allclose(P2, 0.5 * ((T @ P @ T.T) + (T @ P @ T.T).T), rtol=0, atol=1e-12)
        assert np.array_equal(P2, P2.T)
