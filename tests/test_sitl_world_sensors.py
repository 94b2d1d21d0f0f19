"""Sensor models (thesis 2.19-2.25): statistics match the configured parameters over seeded runs."""

import math
from collections import Counter

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sitl.scenario import (
    BaroConfig, DisturbanceConfig, GpsConfig, GpsGlitch, ImuConfig, MagConfig, RangeConfig, Scenario,
    SensorsConfig, StartConfig, TargetConfig, WindConfig, load_scenario,
)
from sitl.sensors import (
    Barometer, BaroReading, Gps, GpsReading, Imu, ImuReading, Magnetometer, MagReading, OUBias, Rangefinder,
    RangeReading, TargetGpsReading, isa_pressure_pa,
)
from sitl.world import World

G = 9.80665


def test_ou_bias_stationary_std_and_correlation_time():
    sigma, tau, dt = 0.3, 5.0, 0.1
    b = OUBias(np.full(2000, sigma), tau, dt, np.random.default_rng(1))  # 2000 independent biases
    x0 = b.b.copy()
    assert x0.std() == pytest.approx(sigma, rel=0.06)
    for _ in range(int(tau / dt)):
        b.step()
    x1 = b.b
    assert x1.std() == pytest.approx(sigma, rel=0.06)  # stays stationary
    assert np.corrcoef(x0, x1)[0, 1] == pytest.approx(math.exp(-1.0), abs=0.05)  # (2.21) decay over tau


def test_ou_bias_scalar_step_is_the_vector_step():
    # step1 (magnetometer, barometer) is a float rewrite of step: the same stream, the same numbers
    a = OUBias(0.3, 5.0, 0.1, np.random.default_rng(4))
    b = OUBias(0.3, 5.0, 0.1, np.random.default_rng(4))
    xa = [float(a.step()[0]) for _ in range(500)]
    xb = [b.step1() for _ in range(500)]
    assert xa == xb
    assert np.array_equal(a.b, b.b) and b.b.shape == (1,)
    assert a.rng.random() == b.rng.random()  # and leaves the generator in the same state


def test_gyro_and_accel_noise_and_bias_statistics():
    cfg = ImuConfig(rate_hz=250, accel_noise_mps2=0.08, gyro_noise_radps=0.01, gyro_bias_sigma_radps=0.003,
                    gyro_bias_tau_s=300)
    biases, gyro_std, acc_std, acc_mean = [], [], [], []
    for seed in range(300):
        imu = Imu(cfg, np.random.default_rng(seed))
        r = [imu.sample(i / 250, [0.0, 0.0, G], [0.0, 0.0, 0.0]) for i in range(100)]
        g = np.array([x.gyro_q_radps for x in r])
        a = np.array([x.accel_q_mps2 for x in r])
        biases.append(imu.gyro_bias.b.copy())
        gyro_std.append(g.std(axis=0))
        acc_std.append(a.std(axis=0))
        acc_mean.append(a.mean(axis=0))
    assert np.array(biases).std() == pytest.approx(0.003, rel=0.08)
    assert np.mean(gyro_std) == pytest.approx(0.01, rel=0.05)
    assert np.mean(acc_std) == pytest.approx(0.08, rel=0.05)
    assert np.mean(acc_mean, axis=0) == pytest.approx([0.0, 0.0, G], abs=0.01)  # (2.19) unbiased


def test_mag_yaw_bias_and_noise():
    cfg = MagConfig(rate_hz=50, noise_rad=0.03, bias_sigma_rad=0.12, bias_tau_s=600)
    errs = []
    for seed in range(300):
        m = Magnetometer(cfg, np.random.default_rng(seed))
        errs.append([m.sample(i / 50, 3.0).yaw_enu_rad - 3.0 for i in range(50)])
    e = np.array(errs)
    e = (e + math.pi) % (2 * math.pi) - math.pi  # readings are wrapped to (-pi, pi]
    assert e.mean(axis=1).std() == pytest.approx(0.12, rel=0.1)  # the bias across runs
    assert e.std(axis=1).mean() == pytest.approx(0.03, rel=0.1)  # the noise within a run


def test_gps_bias_walks_to_about_5m_and_noise():
    cfg = GpsConfig(rate_hz=10, noise_m=0.3, vel_noise_mps=0.1, bias_sigma_m=(2.0, 2.0, 3.0), bias_tau_s=120)
    horiz, noise, vnoise, zb = [], [], [], []
    p, v = np.array([10.0, -5.0, 20.0]), np.array([1.0, 2.0, 0.0])
    for seed in range(300):
        gps = Gps(cfg, np.random.default_rng(seed))
        r = [gps.sample(i / 10, p, v) for i in range(600)]  # one minute
        err = np.array([x.p_e_m for x in r]) - p
        horiz.append(np.hypot(err[:, 0], err[:, 1]))
        noise.append(np.diff(err, axis=0).std(axis=0) / math.sqrt(2))
        vnoise.append((np.array([x.v_e_mps for x in r]) - v).std(axis=0))
        zb.append(err[:, 2].mean())
    horiz = np.concatenate(horiz)
    # thesis 4.3.1: "a gradual random walk to a maximum of about 5 m error"
    assert np.percentile(horiz, 95) == pytest.approx(2.0 * math.sqrt(-2 * math.log(0.05)), rel=0.15)
    assert np.percentile(horiz, 95) < 5.5
    assert np.mean(noise) == pytest.approx(0.3, rel=0.1)
    assert np.mean(vnoise) == pytest.approx(0.1, rel=0.05)
    assert np.std(zb) == pytest.approx(3.0, rel=0.12)


def test_gps_glitch_steps_the_position_for_its_duration():
    cfg = GpsConfig(noise_m=0.0, bias_sigma_m=(0.0, 0.0, 0.0))
    g = Gps(cfg, np.random.default_rng(0), GpsGlitch(t_s=5.0, offset_e_m=(20.0, 0.0, 0.0), duration_s=2.0))
    p, v = np.zeros(3), np.zeros(3)
    assert g.sample(4.9, p, v).p_e_m[0] == pytest.approx(0.0)
    assert g.sample(5.0, p, v).p_e_m[0] == pytest.approx(20.0)
    assert g.sample(6.9, p, v).p_e_m[0] == pytest.approx(20.0)
    assert g.sample(7.0, p, v).p_e_m[0] == pytest.approx(0.0)


def test_baro_bias_drifts_and_pressure_is_isa():
    cfg = BaroConfig(rate_hz=50, noise_m=0.1, bias_sigma_m=0.5, bias_tau_s=300)
    b0, noise = [], []
    for seed in range(300):
        b = Barometer(cfg, 488.0, np.random.default_rng(seed))
        r = [b.sample(i / 50, 10.0) for i in range(100)]
        alt = np.array([x.alt_m for x in r])
        b0.append(alt.mean() - 10.0)
        noise.append(alt.std())
        assert r[0].pressure_pa == pytest.approx(isa_pressure_pa(488.0 + r[0].alt_m))
    assert np.std(b0) == pytest.approx(0.5, rel=0.1)
    assert np.mean(noise) == pytest.approx(0.1, rel=0.1)
    assert isa_pressure_pa(0.0) == pytest.approx(101325.0)
    assert isa_pressure_pa(1000.0) == pytest.approx(89874.6, rel=1e-4)


def test_rangefinder_dropouts_false_short_readings_and_limits():
    cfg = RangeConfig(noise_m=0.02, min_m=0.2, max_m=7.0, dropout_prob=0.1, false_short_prob=0.05)
    rf = Rangefinder(cfg, np.random.default_rng(5))
    r = [rf.sample(i / 20, 4.0).distance_m for i in range(20000)]
    none = sum(d is None for d in r) / len(r)
    short = [d for d in r if d is not None and d < 3.9]
    good = np.array([d for d in r if d is not None and d >= 3.9])
    assert none == pytest.approx(0.1, abs=0.01)
    assert len(short) / len(r) == pytest.approx(0.9 * 0.05, abs=0.006)
    assert min(short) >= 0.2  # false readings are short, never long (thesis 2.25 prefilter rationale)
    assert good.mean() == pytest.approx(4.0, abs=0.002)  # unbiased
    assert good.std() == pytest.approx(0.02, rel=0.05)
    assert rf.sample(0.0, 9.0).distance_m is None  # beyond max: no echo
    assert rf.sample(0.0, None).distance_m is None
    clean = Rangefinder(RangeConfig(dropout_prob=0, false_short_prob=0, noise_m=0), np.random.default_rng(0))
    assert clean.sample(0.0, 0.05).distance_m == pytest.approx(0.2)  # closer than min reads min


def _calm_world(**kw):
    sc = Scenario(
        start=StartConfig(mode="airborne", p_e_m=(0.0, 0.0, 3.0), yaw_deg=0.0),
        wind=WindConfig(), disturbance=DisturbanceConfig(), target=TargetConfig(p0_e_m=(100.0, 0.0, 0.0)),
        **kw,
    )
    return World(sc, seed=1)


def test_world_delivers_each_sensor_at_its_rate_in_time_order():
    w = _calm_world()
    readings = []
    for _ in range(50):
        w.command_attitude(Rotation.identity(), w.hover_thrust_norm)
        readings += w.step(0.02)
    counts = Counter(type(r).__name__ for r in readings)
    s = w.scenario.sensors
    assert counts == {
        "ImuReading": int(s.imu.rate_hz), "MagReading": int(s.mag.rate_hz), "BaroReading": int(s.baro.rate_hz),
        "RangeReading": int(s.range.rate_hz), "GpsReading": int(s.gps.rate_hz),
        "TargetGpsReading": int(w.scenario.target.gps.rate_hz),
    }
    ts = [r.t_s for r in readings]
    assert ts == sorted(ts) and 0.0 < ts[0] and ts[-1] == pytest.approx(1.0)


def test_world_range_reads_height_over_cos_tilt_and_imu_sees_g_at_rest():
    sens = SensorsConfig(range=RangeConfig(noise_m=0.0, dropout_prob=0.0, false_short_prob=0.0))
    w = _calm_world(sensors=sens)
    tilt = math.radians(15)
    w.set_initial_state(np.array([0.0, 0.0, 3.0]), R_e_q=Rotation.from_euler("x", tilt), motors_on=True)
    r = [x for x in w.step(0.05) if isinstance(x, RangeReading)]
    z = w.truth().p_e_m[2]
    assert r[-1].distance_m == pytest.approx(z / math.cos(tilt), rel=0.01)
    # on the ground, disarmed: the accelerometer feels +g up, the rangefinder sees the gear height (min)
    g = Scenario(wind=WindConfig(), target=TargetConfig(p0_e_m=(100.0, 0.0, 0.0)), sensors=sens)
    w2 = World(g, seed=2)
    rs = w2.step(0.2)
    acc = np.mean([x.accel_q_mps2 for x in rs if isinstance(x, ImuReading)], axis=0)
    assert acc == pytest.approx([0.0, 0.0, G], abs=0.02)
    assert [x.distance_m for x in rs if isinstance(x, RangeReading)][-1] == pytest.approx(0.2)


def test_world_range_sees_the_deck_not_the_ground_when_over_the_pad():
    sens = SensorsConfig(range=RangeConfig(noise_m=0.0, dropout_prob=0.0, false_short_prob=0.0))
    sc = Scenario(
        start=StartConfig(mode="airborne", p_e_m=(0.0, 0.0, 3.0)), wind=WindConfig(), sensors=sens,
        target=TargetConfig(p0_e_m=(0.0, 0.0, 0.0), deck_height_m=0.5, deck_size_m=1.0),
    )
    w = World(sc, seed=1)
    r = [x for x in w.step(0.05) if isinstance(x, RangeReading)]
    assert r[-1].distance_m == pytest.approx(w.truth().p_e_m[2] - 0.5, abs=0.005)


def test_sensor_streams_are_independent_of_each_other():
    """Changing the IMU rate must not change the GPS or the wind (separate seeded streams)."""
    sc = load_scenario("thesis")
    a = World(sc, 3)
    b = World(sc.with_overrides(sensors=SensorsConfig(imu=ImuConfig(rate_hz=500.0))), 3)
    ga = [r.p_e_m for r in a.step(1.0) if isinstance(r, GpsReading)]
    gb = [r.p_e_m for r in b.step(1.0) if isinstance(r, GpsReading)]
    assert np.array_equal(np.array(ga), np.array(gb))
    assert np.array_equal(a.truth().wind_e_mps, b.truth().wind_e_mps)


def test_target_gps_reports_the_pad_with_its_own_bias():
    w = World(load_scenario("thesis"), 4)
    errs = []
    for _ in range(20):
        for r in w.step(0.5):
            if isinstance(r, TargetGpsReading):
                errs.append(r.p_e_m - w.pad_pose(r.t_s)[1])
    e = np.array(errs)
    assert 0.05 < np.linalg.norm(e.mean(axis=0)) < 12.0  # biased (2.23), but within a GPS's reach
    assert e.std(axis=0)[:2].max() < 1.0  # the bias walks slowly: 10 s of readings stay together


def test_truth_reports_the_biases_behind_the_readings():
    sens = SensorsConfig(
        imu=ImuConfig(accel_noise_mps2=0.0, gyro_noise_radps=0.0, gyro_bias_sigma_radps=0.01),
        gps=GpsConfig(noise_m=0.0, vel_noise_mps=0.0), baro=BaroConfig(noise_m=0.0),
        mag=MagConfig(noise_rad=0.0),
    )
    sc = Scenario(wind=WindConfig(), target=TargetConfig(p0_e_m=(50.0, 0.0, 0.0)), sensors=sens)
    w = World(sc, 6)  # on the ground, at rest: truth is known exactly
    rs = w.step(0.2)
    tr = w.truth()
    gps = [r for r in rs if isinstance(r, GpsReading)][-1]
    imu = [r for r in rs if isinstance(r, ImuReading)][-1]
    baro = [r for r in rs if isinstance(r, BaroReading)][-1]
    mag = [r for r in rs if isinstance(r, MagReading)][-1]
    assert gps.p_e_m - tr.p_e_m == pytest.approx(tr.biases["gps_e_m"], abs=1e-12)
    assert imu.gyro_q_radps == pytest.approx(tr.biases["gyro_q_radps"], abs=1e-12)
    assert baro.alt_m - tr.p_e_m[2] == pytest.approx(tr.biases["baro_m"], abs=1e-12)
    assert math.remainder(mag.yaw_enu_rad - math.radians(90.0) - tr.biases["mag_rad"], 2 * math.pi) == pytest.approx(0, abs=1e-9)


def test_baro_static_port_error_grows_with_airspeed():
    cfg = BaroConfig(noise_m=0.0, bias_sigma_m=0.0, airspeed_error_coeff=0.5)
    b = Barometer(cfg, 0.0, np.random.default_rng(0))
    assert b.sample(0.0, 10.0, 0.0).alt_m == pytest.approx(10.0)
    assert b.sample(0.0, 10.0, 8.0).alt_m == pytest.approx(10.0 - 0.5 * 64.0 / (2 * G))


def test_gps_latency_reports_where_the_vehicle_was():
    gps = GpsConfig(noise_m=0.0, vel_noise_mps=0.0, bias_sigma_m=(0.0, 0.0, 0.0), delay_s=0.2)
    sc = Scenario(start=StartConfig(mode="airborne", p_e_m=(0.0, 0.0, 50.0), v_e_mps=(5.0, 0.0, 0.0), yaw_deg=0.0),
                  wind=WindConfig(base_e_mps=(5.0, 0.0, 0.0)), disturbance=DisturbanceConfig(),
                  target=TargetConfig(p0_e_m=(500.0, 0.0, 0.0)), sensors=SensorsConfig(gps=gps))
    w = World(sc, 1)  # flying with the wind at 5 m/s: no drag, constant velocity
    fixes = []
    for _ in range(50):
        w.command_attitude(Rotation.identity(), w.hover_thrust_norm)
        fixes += [r for r in w.step(0.02) if isinstance(r, GpsReading)]
    last = fixes[-1]
    assert last.t_s == pytest.approx(w.t_s)
    assert last.p_e_m[0] == pytest.approx(w.truth().p_e_m[0] - 5.0 * 0.2, abs=1e-6)
    assert last.v_e_mps[0] == pytest.approx(5.0, abs=1e-6)
    assert fixes[0].p_e_m[0] == pytest.approx(0.0, abs=1e-9)  # at t=0.1 s, clipped to the start of history


def test_accelerometer_feels_thrust_along_body_z_in_a_banked_turn():
    """(2.19): specific force = (thrust + drag) / m in body axes; no drag -> [0, 0, T/m] at any attitude."""
    import dataclasses

    from sitl.vehicle import load_vehicle

    veh = dataclasses.replace(load_vehicle("pelican"), drag_trans=(0.0, 0.0, 0.0))
    sens = SensorsConfig(imu=ImuConfig(accel_noise_mps2=0.0))
    sc = Scenario(start=StartConfig(mode="airborne", p_e_m=(0.0, 0.0, 50.0)), wind=WindConfig(),
                  disturbance=DisturbanceConfig(), target=TargetConfig(p0_e_m=(500.0, 0.0, 0.0)), sensors=sens)
    w = World(sc, 1, vehicle=veh)
    R = Rotation.from_euler("ZYX", [0.0, 12.0, -20.0], degrees=True)
    c = 0.6
    for _ in range(60):
        w.command_attitude(R, c)
        rs = w.step(0.02)
    acc = [r.accel_q_mps2 for r in rs if isinstance(r, ImuReading)][-1]
    assert acc[:2] == pytest.approx([0.0, 0.0], abs=1e-3)
    assert acc[2] == pytest.approx(veh.thrust_n(c) / veh.mass_kg, rel=1e-3)
    # and the world acceleration is that specific force rotated into E, minus g
    tr = w.truth()
    assert tr.a_e_mps2 == pytest.approx(tr.R_e_q.apply(acc) - [0.0, 0.0, G], abs=1e-3)
