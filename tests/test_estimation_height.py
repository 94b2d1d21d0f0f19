"""Height estimator (3.20)-(3.25) and the sonar pre-filter of 2.3.1."""

import dataclasses

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from estimation.height import (
    C_baro,
    C_camera,
    C_sonar,
    HeightEstimator,
    HeightEstimatorConfig,
    height_step,
    height_update,
    vertical_accel_from_imu,
)
from estimation.measurements import BaroSample, RangeSample
from estimation.sonar_prefilter import SonarPrefilter, SonarPrefilterConfig, SonarPrefilterState, sonar_prefilter_step


def test_measurement_matrices_are_the_thesis_ones():
    assert np.array_equal(C_baro("relative", True), [[1, 0, 1, 1], [0, 1, 0, 0]])
    assert np.array_equal(C_sonar("relative"), [[1, 0, 0, 1]])
    assert np.array_equal(C_camera("relative"), [[1, 0, 0, 0]])
    assert np.array_equal(C_baro("inertial", False), [[1, 0, 1]])
    assert np.array_equal(C_sonar("inertial"), [[1, 0, 0]])
    with pytest.raises(ValueError):
        C_camera("inertial")


def _descent(est, rng, *, b_baro, b_sonar, T=30.0, with_camera=True, climb=True):
    """Vehicle descends from 6 m to 1 m above the pad at 1/6 m/s; returns truth at end."""
    dt = 0.02
    z, dz = 6.0, -5.0 / T
    est.dz_err = []
    for k in range(int(T / dt) + 1):
        t = k * dt
        z_t = z + dz * t
        est.propagate(t, rng.normal() * 0.1)  # true accel 0, measured with noise
        if k % 5 == 0:
            est.on_baro(BaroSample(t, z_t + b_sonar + b_baro + rng.normal() * 0.3),
                        climb_rate_mps=(dz + rng.normal() * 0.1) if climb else None)
        if k % 2 == 0:
            est.on_range(RangeSample(t, z_t + b_sonar + rng.normal() * 0.02))
        if with_camera and k % 3 == 0:
            est.on_camera_height(t - 0.06, z + dz * (t - 0.06) + rng.normal() * 0.03, 0.03**2)
        if t > 10.0:
            est.dz_err.append(est.state.dz_mps - dz)
    return z + dz * T


def test_relative_variant_biases_converge():
    rng = np.random.default_rng(2)
    est = HeightEstimator(HeightEstimatorConfig(variant="relative"))
    z_end = _descent(est, rng, b_baro=2.5, b_sonar=0.4)
    s = est.state
    assert s.z_m == pytest.approx(z_end, abs=0.05)
    assert s.b_sonar_m == pytest.approx(0.4, abs=0.05)
    assert s.b_baro_m == pytest.approx(2.5, abs=0.3)
    assert np.sqrt(np.mean(np.square(est.dz_err))) < 0.08


def test_inertial_variant_estimates_baro_bias_from_sonar():
    rng = np.random.default_rng(3)
    est = HeightEstimator(HeightEstimatorConfig(variant="inertial"))
    z_end = _descent(est, rng, b_baro=-1.5, b_sonar=0.0, with_camera=False, climb=False)
    s = est.state
    assert s.z_m == pytest.approx(z_end, abs=0.05)
    assert s.b_baro_m == pytest.approx(-1.5, abs=0.3)
    assert est.on_camera_height(1.0, 3.0, 0.01).status == "invalid"


def test_false_sonar_readings_do_not_reach_the_filter():
    rng = np.random.default_rng(4)
    est = HeightEstimator(HeightEstimatorConfig(variant="relative"))
    dt = 0.02
    for k in range(500):
        t = k * dt
        est.propagate(t, 0.0)
        if k % 5 == 0:
            est.on_camera_height(t, 4.0 + rng.normal() * 0.02, 0.02**2)
        reading = 4.0 + rng.normal() * 0.02
        if k % 7 == 0:
            reading = 0.6  # down-wash echo: false short reading
        if k % 11 == 0:
            reading = None  # missed ping
        est.on_range(RangeSample(t, reading))
    assert est.state.z_m == pytest.approx(4.0, abs=0.03)
    assert abs(est.state.b_sonar_m) < 0.05
    assert est.prefilter.rejected.get("short", 0) >= 60
    assert est.prefilter.rejected.get("no_echo", 0) >= 40


def test_class_matches_pure_functions():
    cfg = HeightEstimatorConfig(variant="relative", capture_offsets=False)
    est = HeightEstimator(cfg)
    est.initialise(0.0, 5.0)
    x = np.array([5.0, 0, 0, 0])
    P = np.diag([cfg.init_sigma_z_m, cfg.init_sigma_dz_mps, cfg.init_sigma_b_baro_m, cfg.init_sigma_b_sonar_m]) ** 2
    for k in range(1, 20):
        est.propagate(k * 0.05, 0.3)
        x, P = height_step(x, P, 0.05, 0.3, cfg)
        if k % 4 == 0:
            est.on_baro(BaroSample(k * 0.05, 6.0), climb_rate_mps=0.1)
            r = height_update(x, P, np.array([6.0, 0.1]), C_baro("relative", True),
                              np.diag([cfg.sigma_baro_m**2, cfg.sigma_climb_mps**2]), cfg.nis_gate_2dof)
            x, P = r.x, r.P
    s = est.state
    assert np.allclose([s.z_m, s.dz_mps, s.b_baro_m, s.b_sonar_m], x)
    assert np.allclose(s.cov, P)


def test_vertical_accel_from_imu():
    R = Rotation.from_euler("ZYX", [0.4, 0.2, 0.1])
    assert vertical_accel_from_imu(R, R.inv().apply([0, 0, 9.80665 + 1.0])) == pytest.approx(1.0)


def test_sonar_tilt_correction():
    est = HeightEstimator(HeightEstimatorConfig(variant="inertial"))
    R = Rotation.from_euler("ZYX", [0.0, 0.0, np.deg2rad(20)])
    out = est.on_range(RangeSample(0.0, 3.0), R_e_q=R)
    assert out.status == "initialised"
    assert est.state.z_m == pytest.approx(3.0 * np.cos(np.deg2rad(20)))


# ----------------------------------------------------------------- pre-filter


def test_prefilter_rejects_no_echo_out_of_range_spike_and_short():
    pf = SonarPrefilter(SonarPrefilterConfig(confirm_count=3))
    assert pf.check(RangeSample(0.0, 3.0)).reason == "ok"
    assert pf.check(RangeSample(0.05, None)).reason == "no_echo"
    assert pf.check(RangeSample(0.1, 7.0)).reason == "out_of_range"  # pinned at max = no echo
    assert pf.check(RangeSample(0.15, 0.1)).reason == "out_of_range"
    assert pf.check(RangeSample(0.2, float("nan"))).reason == "out_of_range"
    assert pf.check(RangeSample(0.25, 5.5)).reason == "jump"
    assert pf.check(RangeSample(0.3, 1.0)).reason == "short"
    assert pf.check(RangeSample(0.35, 3.02)).accepted


def test_prefilter_confirms_a_real_step_after_consistent_readings():
    cfg = SonarPrefilterConfig(confirm_count=3)
    pf = SonarPrefilter(cfg)
    pf.check(RangeSample(0.0, 3.0))
    verdicts = [pf.check(RangeSample(0.05 * i, 2.2)) for i in range(1, 5)]  # flew over a 0.8 m deck
    assert [v.accepted for v in verdicts] == [False, False, True, True]
    assert verdicts[2].reason == "confirmed"


def test_prefilter_uses_expected_height_when_reference_is_stale():
    cfg = SonarPrefilterConfig(ref_timeout_s=0.5)
    s = SonarPrefilterState(t_ref_s=0.0, ref_m=3.0)
    _, v = sonar_prefilter_step(s, RangeSample(2.0, 1.0), 5.0, cfg)
    assert not v.accepted and v.reason == "short"
    _, v = sonar_prefilter_step(s, RangeSample(2.0, 5.1), 5.0, cfg)
    assert v.accepted


def test_large_offsets_are_captured_not_gated_out():
    """Pad on a 7 m roof: baro reads 12 m at 5 m above the pad; sonar first sees the ground 6.9 m
    below the roof beside it, then the roof.  Without capture both would be gated out for good."""
    rng = np.random.default_rng(6)
    est = HeightEstimator(HeightEstimatorConfig(variant="relative"))
    dt = 0.02
    statuses = []
    for k in range(1000):
        t = k * dt
        z = 5.0
        est.propagate(t, 0.0)
        if k % 3 == 0:
            est.on_camera_height(t, z + rng.normal() * 0.02, 0.02**2)
        if k % 5 == 0:
            statuses.append(est.on_baro(BaroSample(t, z + 7.0 + rng.normal() * 0.1)).status)
        beside = k < 400  # first beside the roof (sonar sees 6 m more), then over it
        est.on_range(RangeSample(t, (6.9 if beside else 0.0) + z + rng.normal() * 0.01, max_m=20.0))
    s = est.state
    assert statuses[0] == "captured" and statuses.count("accepted") > 150
    assert s.b_baro_m + s.b_sonar_m == pytest.approx(7.0, abs=0.1)
    assert abs(s.b_sonar_m) < 0.05  # relearnt after the step to the roof
    assert s.z_m == pytest.approx(5.0, abs=0.03)


# --------------------------------------------------------------------------- the pad's vertical motion


def test_with_the_pads_vertical_velocity_the_matrices_grow_by_its_column():
    assert HeightEstimatorConfig().n_states == 4  # default: the thesis's four states
    assert HeightEstimatorConfig(q_deck_accel=0.5).n_states == 5
    assert HeightEstimatorConfig(variant="inertial", q_deck_accel=0.5).n_states == 3  # no pad to move
    # the autopilot's climb rate is the vehicle's own: dz (above the pad) + w (the pad's)
    assert np.array_equal(C_baro("relative", True, 5), [[1, 0, 1, 1, 0], [0, 1, 0, 0, 1]])
    assert np.array_equal(C_sonar("relative", 5), [[1, 0, 0, 1, 0]])  # the deck under the sonar moves with it
    assert np.array_equal(C_camera("relative", 5), [[1, 0, 0, 0, 0]])


def test_the_pad_motion_process_noise_is_the_integral_of_its_response():
    """Q of the fifth state against Van Loan's method (expm of the continuous system) on the same model:
    z' = dz, dz' = a_z - a_p, b_baro' = w, w' = a_p, a_p white with density q."""
    from scipy.linalg import expm

    from estimation.height import _height_model

    cfg = HeightEstimatorConfig(q_deck_accel=0.7, q_accel=0.0, q_b_baro=0.0, q_b_sonar=0.0)
    dt = 0.05
    F, _, Q = _height_model(dt, 5, cfg)
    A = np.zeros((5, 5))
    A[0, 1] = 1.0
    A[2, 4] = 1.0
    G = np.array([[0.0], [-1.0], [0.0], [0.0], [1.0]])
    M = np.zeros((10, 10))
    M[:5, :5] = -A
    M[:5, 5:] = G @ G.T * cfg.q_deck_accel
    M[5:, 5:] = A.T
    E = expm(M * dt)
    Phi = E[5:, 5:].T
    Q_ref = Phi @ E[:5, 5:]
    assert np.allclose(F, Phi)
    assert np.allclose(Q, Q_ref, atol=1e-12)


def _heaving_pad(est, rng, *, T=24.0, amp_m=1.0, period_s=8.0):
    """The vehicle holds 3 m above the sea (a_z 0, climb rate 0) over a pad heaving amp_m at period_s;
    camera heights above the pad at ~17 Hz, late by 60 ms; baro 10 Hz.  Returns the errors of dz
    (the rate above the pad) and of z after 8 s."""
    dt = 0.02
    w = 2 * np.pi / period_s
    h_pad = lambda t: amp_m * np.sin(w * t)  # noqa: E731
    dz_err, z_err, baro_err = [], [], []
    est.initialise(0.0, 3.0, -amp_m * w)
    for k in range(int(T / dt) + 1):
        t = k * dt
        est.propagate(t, rng.normal() * 0.1)
        if k % 5 == 0:
            est.on_baro(BaroSample(t, 3.0 + 1.5 + rng.normal() * 0.3), climb_rate_mps=rng.normal() * 0.1)
        if k % 2 == 0:  # the deck under the sonar heaves with the pad
            est.on_range(RangeSample(t, 3.0 - h_pad(t) + rng.normal() * 0.02))
        if k % 3 == 0:
            tc = t - 0.06
            est.on_camera_height(tc, 3.0 - h_pad(tc) + rng.normal() * 0.02, 0.02**2)
        if t > 8.0:
            s = est.state
            dz_err.append(s.dz_mps - (-amp_m * w * np.cos(w * t)))
            z_err.append(s.z_m - (3.0 - h_pad(t)))
            # the barometer's offset to the pad: the pad's height over the barometer's zero
            baro_err.append(s.b_baro_m + s.b_sonar_m - (1.5 + h_pad(t)))
    return tuple(float(np.sqrt(np.mean(np.square(e)))) for e in (dz_err, z_err, baro_err))


def _shipped() -> HeightEstimatorConfig:
    from guidance.params import load_lander_config

    cfg = load_lander_config("lander_ship").height_filter
    assert cfg.n_states == 5  # the pad-on-a-ship config (lander_tuned keeps the thesis's four)
    return cfg


def test_a_heaving_deck_is_tracked_only_with_the_pads_vertical_velocity():
    """1 m of heave at 8 s (0.79 m/s of deck speed): the four-state filter believes the climb rate (the
    vehicle's own) is the rate above the pad and is wrong by most of the deck's speed; with w (at the
    shipped q_deck_accel) it is not.  (The ship world: the old filter put the vehicle 0.5-1 m higher
    than it was at contact.)"""
    four = _heaving_pad(HeightEstimator(HeightEstimatorConfig()), np.random.default_rng(3))
    five = _heaving_pad(HeightEstimator(_shipped()), np.random.default_rng(3))
    assert four[0] > 0.4, four
    assert five[0] < 0.2, five
    assert five[1] < 0.05, five
    assert five[2] < 0.15, five  # b_baro moves with the pad (F[2, 4]): not a bias fought as one


def test_on_a_pad_that_does_not_move_the_fifth_state_costs_little():
    cfg5 = _shipped()
    cfg4 = dataclasses.replace(cfg5, q_deck_accel=0.0)
    e4, e5 = HeightEstimator(cfg4), HeightEstimator(cfg5)
    z4 = _descent(e4, np.random.default_rng(2), b_baro=2.5, b_sonar=0.4)
    z5 = _descent(e5, np.random.default_rng(2), b_baro=2.5, b_sonar=0.4)
    assert e5.state.z_m == pytest.approx(z5, abs=0.05)
    rms4, rms5 = (np.sqrt(np.mean(np.square(e.dz_err))) for e in (e4, e5))
    assert rms5 < 0.12 and rms5 < 1.6 * rms4, (rms4, rms5)
    assert abs(e5.state.v_deck_mps) < 0.1
