"""Delayed fusion replay: a late measurement interleaved with on-time ones equals in-order fusion."""

import numpy as np
import pytest

from estimation import kalman
from estimation.delayed import DelayedFusion
from estimation.height import HeightEstimator, HeightEstimatorConfig
from estimation.measurements import BaroSample, RangeSample


def _step(x, P, dt, u):
    F = kalman.cv_transition(dt, 1)
    return kalman.predict(x, P, F, kalman.cv_process_noise(dt, 0.3, 1), kalman.cv_input(dt, 1), np.array([u]))


def _upd(z, H):
    def fn(x, P):
        if x is None:
            return np.array([z, 0.0]), np.eye(2), True, "init"
        r = kalman.update(x, P, np.array([z]), np.array([H]), np.array([[0.04]]))
        return r.x, r.P, r.accepted, "ok"
    return fn


@pytest.mark.parametrize("seed", range(5))
def test_late_update_between_on_time_updates_of_another_sensor(seed):
    rng = np.random.default_rng(seed)
    dt = 0.01
    n = 120
    inputs = rng.normal(size=n)
    # sensor A (position) on time every 3 steps; sensor B (velocity) captured at
    # odd instants inside steps and delivered 7 steps later.
    a_at = {k: rng.normal() for k in range(3, n, 3)}
    b_caps = [(k, rng.uniform(0.1, 0.9), rng.normal()) for k in range(10, n - 10, 10)]

    ref = DelayedFusion(_step, 0.5)
    ref.propagate(0.0, 0.0)
    ref.fuse_at(0.0, _upd(0.0, [1.0, 0.0]))
    late = DelayedFusion(_step, 0.5)
    late.propagate(0.0, 0.0)
    late.fuse_at(0.0, _upd(0.0, [1.0, 0.0]))
    pending = []
    for k in range(1, n):
        t0, t1 = (k - 1) * dt, k * dt
        for kb, frac, zb in b_caps:
            if kb == k:
                tc = t0 + frac * dt
                ref.propagate(tc, inputs[k])
                ref.fuse_at(tc, _upd(zb, [0.0, 1.0]))
                pending.append((k + 7, tc, zb))
        ref.propagate(t1, inputs[k])
        late.propagate(t1, inputs[k])
        if k in a_at:
            ref.fuse_at(t1, _upd(a_at[k], [1.0, 0.0]))
            late.fuse_at(t1, _upd(a_at[k], [1.0, 0.0]))
        for item in [p for p in pending if p[0] == k]:
            st = late.fuse_at(item[1], _upd(item[2], [0.0, 1.0]))
            assert st.accepted and st.replayed_steps >= 7
            pending.remove(item)
    assert np.allclose(late.x, ref.x, atol=1e-12)
    assert np.allclose(late.P, ref.P, atol=1e-12)


def test_height_filter_late_camera_with_on_time_sonar_equals_in_order():
    cfg = HeightEstimatorConfig(variant="relative")
    ref, late = HeightEstimator(cfg), HeightEstimator(cfg)
    rng = np.random.default_rng(9)
    pending = []
    for e in (ref, late):
        e.initialise(0.0, 5.0)
    for k in range(1, 200):
        t = k * 0.02
        a = rng.normal() * 0.1
        cam = None
        if k % 4 == 0 and k < 190:
            cam = (t - 0.01, 5.0 + rng.normal() * 0.02)
            ref.propagate(cam[0], a)
            ref.on_camera_height(cam[0], cam[1], 0.02**2)
            pending.append((k + 5, cam))
        s = RangeSample(t, 5.3 + rng.normal() * 0.02)
        b = BaroSample(t, 7.0 + rng.normal() * 0.3)
        for e in (ref, late):
            e.propagate(t, a)
            e.on_range(s)
            if k % 5 == 0:
                e.on_baro(b)
        for item in [p for p in pending if p[0] == k]:
            assert late.on_camera_height(item[1][0], item[1][1], 0.02**2).accepted
            pending.remove(item)
    assert np.allclose(late.state.cov, ref.state.cov, atol=1e-12)
    assert late.state.z_m == pytest.approx(ref.state.z_m, abs=1e-10)
    assert late.state.b_sonar_m == pytest.approx(ref.state.b_sonar_m, abs=1e-10)
    assert late.state.b_sonar_m == pytest.approx(0.3, abs=0.05)


def test_horizon_must_be_positive():
    with pytest.raises(ValueError):
        DelayedFusion(_step, 0.0)
