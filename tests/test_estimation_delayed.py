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


def test_future_stamped_measurement_is_refused_and_the_filter_keeps_running():
    """A measurement stamped far ahead (a bad clock) must not carry an input-driven filter ahead: it
    would then drop every later input as out of order and freeze until the clock caught up."""
    df = DelayedFusion(_step, 0.5, max_lead_s=0.25)
    df.propagate(0.0, 0.0)
    df.fuse_at(0.0, _upd(0.0, [1.0, 0.0]))
    for k in range(1, 11):
        df.propagate(k * 0.01, 1.0)
    x_before = df.x.copy()
    st = df.fuse_at(0.1 + 10.0, _upd(5.0, [1.0, 0.0]))
    assert st.status == "too_new" and not st.accepted and "10.000 s" in st.info
    assert df.t == pytest.approx(0.1) and np.array_equal(df.x, x_before)
    for k in range(11, 21):  # the inputs that follow still move it
        df.propagate(k * 0.01, 1.0)
    assert df.t == pytest.approx(0.2) and df.n_out_of_order_inputs == 0
    assert df.x[1] > x_before[1]  # accelerating at 1 m/s^2
    # within the lead: propagated to the stamp and fused, as before
    assert df.fuse_at(0.2 + 0.1, _upd(0.0, [1.0, 0.0])).accepted and df.t == pytest.approx(0.3)
    # without max_lead_s (a measurement-driven filter) a lead is never refused
    free = DelayedFusion(_step, 0.5)
    free.propagate(0.0, 0.0)
    assert free.fuse_at(30.0, _upd(1.0, [1.0, 0.0])).accepted and free.t == 30.0
    with pytest.raises(ValueError):
        DelayedFusion(_step, 0.5, max_lead_s=-1.0)


def test_relative_and_height_filters_refuse_future_camera_stamps():
    from scipy.spatial.transform import Rotation

    from estimation.measurements import PadObservation
    from estimation.relative import RelativeEstimator, RelativeEstimatorConfig

    def pad(t):
        return PadObservation(t_capture_s=t, p_rel_q0_m=np.array([1.0, 0.0, -5.0]), cov_q0_m2=np.eye(3) * 1e-3,
                              R_q0_m=Rotation.identity())

    rel = RelativeEstimator(RelativeEstimatorConfig())
    rel.propagate(0.0, np.zeros(3), 0.0)
    assert rel.on_observation(pad(0.0)).status == "initialised"
    for k in range(1, 11):
        rel.propagate(k * 0.01, np.zeros(3), 0.0)
    assert rel.on_observation(pad(0.1 + 5.0)).status == "too_new" and rel.n_too_new == 1
    rel.propagate(0.2, np.zeros(3), 0.0)
    assert rel.t_s == pytest.approx(0.2)  # still driven by the IMU, not stuck at 5.1 s
    assert rel.on_observation(pad(0.2)).accepted

    h = HeightEstimator(HeightEstimatorConfig())
    h.propagate(0.0, 0.0)
    h.on_baro(BaroSample(0.0, 10.0))
    for k in range(1, 11):
        h.propagate(k * 0.01, 0.0)
    assert h.on_camera_height(0.1 + 5.0, 10.0, 0.01).status == "too_new"
    h.propagate(0.2, 0.0)
    assert h.on_camera_height(0.2, 10.0, 0.01).status != "too_new"


@pytest.mark.parametrize("late", [False, True])
def test_a_peek_then_fusing_at_that_instant_equals_fusing_without_the_peek(late):
    """The camera asks for the prediction at a frame's capture time, then the frame is fused there:
    the fusion may reuse that prediction's step (peek's memo), and must give the same state to the
    bit as a filter never asked; a caller changing the peeked arrays must not reach the filter."""
    calls = []

    def counted(x, P, dt, u):
        calls.append(dt)
        return _step(x, P, dt, u)

    rng = np.random.default_rng(3)
    plain, memo = DelayedFusion(_step, 0.5), DelayedFusion(counted, 0.5)
    for f in (plain, memo):
        f.propagate(0.0, 0.0)
        f.fuse_at(0.0, _upd(0.0, [1.0, 0.0]))
    t, fused = 0.0, 0
    for k in range(1, 60):
        t = round(k * 0.02 + rng.uniform(-0.003, 0.003), 6)
        u = float(rng.normal())
        for f in (plain, memo):
            f.propagate(t, u)
        tc = t + 0.007  # ahead of the filter: fused on time, propagating to it first
        x_p, P_p = memo.peek(tc)
        x_p += 100.0  # the caller's arrays are its own
        P_p *= 3.0
        if late:  # an input arrives between the peek and the frame: the frame is late, replayed, and
            t_next = tc + 0.005  # its step to tc holds this new input, not the one the peek held
            u2 = float(rng.normal())
            for f in (plain, memo):
                f.propagate(t_next, u2)
        n0 = len(calls)
        z = float(rng.normal())
        for f in (plain, memo):
            assert f.fuse_at(tc, _upd(z, [1.0, 0.0])).accepted
        fused += 1
        if not late:  # the fusion's step to tc is the one the peek took: not run again
            assert len(calls) == n0
        assert np.array_equal(plain.x, memo.x) and np.array_equal(plain.P, memo.P)
        assert np.array_equal(*(f.peek(t + 0.013)[0] for f in (plain, memo)))
    assert fused == 59
