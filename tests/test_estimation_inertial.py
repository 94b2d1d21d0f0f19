"""Inertial-stage filters (4.3.1): target CV filter from GPS, vehicle filter from nav + accelerometer."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from estimation import kalman
from estimation.inertial import (
    TargetCvConfig,
    TargetCvFilter,
    VehicleInertialFilter,
    accel_e_from_imu,
    cv_step,
    pos_vel_update,
)
from estimation.measurements import BaroSample, TargetGpsSample, VehicleNavSample


def _target_run(seed, v_true, report_velocity=False, glitch_at=None, T=30.0):
    rng = np.random.default_rng(seed)
    f = TargetCvFilter()
    p0 = np.array([50.0, -20.0, 0.0])
    out = []
    for k in range(int(T * 10)):
        t = 0.1 * k
        p = p0 + v_true * t
        meas = p + rng.normal(size=3) * 1.0
        if glitch_at is not None and glitch_at[0] <= t < glitch_at[1]:
            meas = meas + np.array([20.0, 0.0, 0.0])
        v = v_true + rng.normal(size=3) * 0.3 if report_velocity else None
        status = f.on_gps(TargetGpsSample(t, meas, v))
        out.append((t, status, f.state))
    return f, out


@pytest.mark.parametrize("report_velocity", [False, True])
def test_target_cv_velocity_converges(report_velocity):
    v_true = np.array([4.0, -3.0, 0.0])
    errs = []
    for seed in range(10):
        f, out = _target_run(seed, v_true, report_velocity)
        e = f.state.v_e_mps - v_true
        errs.append(np.linalg.norm(e))
        # Consistent with its own covariance (3-dof NIS of the velocity error, 99.9 %).
        assert kalman.nis(e, f.state.cov[3:, 3:]) < kalman.chi2_threshold(3, 0.999)
    # Initial velocity is unknown (sigma 3 m/s); a raw 10 Hz GPS difference has ~14 m/s noise.
    assert np.mean(errs) < (0.3 if report_velocity else 0.6)


def test_target_prediction_extrapolates_constant_velocity():
    v_true = np.array([5.0, 0.0, 0.0])
    f, _ = _target_run(1, v_true, True)
    s = f.state
    p = f.predict(s.t_s + 2.0)
    assert np.allclose(p.p_e_m - s.p_e_m, s.v_e_mps * 2.0)
    assert f.state.t_s == s.t_s  # no side effects


def test_gps_glitch_is_gated_then_accepted_if_it_persists():
    v_true = np.array([3.0, 0.0, 0.0])
    # 0.5 s glitch: all rejected, estimate unharmed.
    f, out = _target_run(2, v_true, glitch_at=(20.0, 20.5))
    statuses = [s for t, s, _ in out if 20.0 <= t < 20.5]
    assert statuses and all(s == "rejected" for s in statuses)
    after = [st for t, s, st in out if 20.0 <= t < 20.5]
    truth_x = 50.0 + 3.0 * np.array([st.t_s for st in after])
    assert np.max(np.abs(np.array([st.p_e_m[0] for st in after]) - truth_x)) < 3.0
    # A persistent 20 m step: after reinit_after_rejections reports the filter follows it.
    f2, out2 = _target_run(2, v_true, glitch_at=(20.0, 40.0))
    assert f2.n_reinit >= 1
    assert abs(f2.state.p_e_m[0] - (50.0 + 3.0 * f2.state.t_s + 20.0)) < 3.0


def test_target_class_matches_pure_functions():
    cfg = TargetCvConfig()
    f = TargetCvFilter(cfg)
    rng = np.random.default_rng(4)
    zs = [rng.normal(size=3) + np.array([0.5 * k, 0, 0]) for k in range(20)]
    f.on_gps(TargetGpsSample(0.0, zs[0]))
    x = np.concatenate([zs[0], np.zeros(3)])
    P = np.diag([cfg.sigma_pos_m**2] * 3 + [cfg.init_sigma_vel_mps**2] * 3)
    q = np.array([cfg.q_accel_xy, cfg.q_accel_xy, cfg.q_accel_z])
    for k in range(1, 20):
        f.on_gps(TargetGpsSample(0.1 * k, zs[k]))
        x, P = cv_step(x, P, 0.1, None, q)
        r = pos_vel_update(x, P, zs[k], None, cfg.sigma_pos_m, cfg.sigma_vel_mps, cfg.nis_gate_3dof)
        x, P = r.x, r.P
    assert np.allclose(f.state.p_e_m, x[:3]) and np.allclose(f.state.v_e_mps, x[3:])
    assert np.allclose(f.state.cov, P)


def test_vehicle_filter_follows_acceleration_between_nav_reports():
    rng = np.random.default_rng(0)
    f = VehicleInertialFilter()
    a = np.array([1.0, -0.5, 0.2])
    R = Rotation.from_euler("ZYX", [0.3, 0.1, 0.05])
    dt = 0.01
    errs = []
    for k in range(0, 1000):
        t = k * dt
        p = 0.5 * a * t * t
        v = a * t
        f_q = R.inv().apply(a + np.array([0, 0, 9.80665]))
        f.propagate(t, accel_e_from_imu(R, f_q + rng.normal(size=3) * 0.05))
        if k % 20 == 0:
            assert f.on_nav(VehicleNavSample(t, p + rng.normal(size=3) * 0.3, v + rng.normal(size=3) * 0.1)) in (
                "accepted", "initialised")
        if k % 10 == 0:
            f.on_baro(BaroSample(t, p[2] + rng.normal() * 0.3))
        if k > 300:
            errs.append(np.linalg.norm(f.state.v_e_mps - v))
    # Better than the raw nav velocity (0.1 m/s per axis -> 0.17 m/s norm), and no drift
    # between reports although the vehicle accelerates at 1.1 m/s^2.
    assert np.sqrt(np.mean(np.square(errs))) < 0.14
    assert max(errs) < 0.35


def test_invalid_samples_refused():
    f = TargetCvFilter()
    assert f.on_gps(TargetGpsSample(0.0, np.array([np.nan, 0, 0]))) == "invalid"
    assert f.state is None


def test_vehicle_class_matches_pure_functions():
    from estimation.inertial import VehicleInertialConfig

    cfg = VehicleInertialConfig()
    f = VehicleInertialFilter(cfg)
    rng = np.random.default_rng(8)
    q = np.full(3, cfg.q_accel)
    f.propagate(0.0, np.zeros(3))
    p0, v0 = rng.normal(size=3), rng.normal(size=3)
    f.on_nav(VehicleNavSample(0.0, p0, v0))
    x = np.concatenate([p0, v0])
    P = np.diag([cfg.sigma_pos_m**2] * 3 + [cfg.sigma_vel_mps**2] * 3)
    for k in range(1, 40):
        a = rng.normal(size=3)
        f.propagate(0.01 * k, a)
        x, P = cv_step(x, P, 0.01, a, q)
        if k % 10 == 0:
            p, v = x[:3] + rng.normal(size=3) * 0.3, x[3:] + rng.normal(size=3) * 0.1
            f.on_nav(VehicleNavSample(0.01 * k, p, v))
            r = pos_vel_update(x, P, p, v, cfg.sigma_pos_m, cfg.sigma_vel_mps, cfg.nis_gate)
            x, P = r.x, r.P
    assert np.allclose(f.state.p_e_m, x[:3]) and np.allclose(f.state.v_e_mps, x[3:])
    assert np.allclose(f.state.cov, P)
