"""Vehicle model pieces: thrust map (4.1), mixer (2.11), attitude controller, vehicle configs."""

import dataclasses
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from config.loader import ConfigError
from sitl.attitude_control import AttitudeController
from sitl.scenario import DisturbanceConfig, Scenario, StartConfig, TargetConfig, WindConfig
from sitl.vehicle import RigidBody, VehicleParams, load_vehicle, mix
from sitl.world import World

G = 9.80665
ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("name", ["pelican", "racer250"])
def test_thrust_map_round_trip_and_hover(name):
    v = load_vehicle(name)
    for c in np.linspace(0.05, 1.0, 20):
        assert v.thrust_norm_for(v.thrust_n(c)) == pytest.approx(c, abs=1e-9)
    h = v.hover_thrust_norm(G)
    assert v.thrust_n(h) == pytest.approx(v.mass_kg * G, rel=1e-9)
    assert 0.2 < h < 0.7  # both leave control authority above and below hover
    assert v.thrust_n(-1.0) == v.thrust_n(0.0) >= 0.0 and v.thrust_n(2.0) == v.thrust_n(1.0)


def test_pelican_uses_the_thesis_thrust_map():
    v = load_vehicle("pelican")
    assert v.thrust_map_n == (23.133, 21.646, -0.492)
    assert v.mass_kg == pytest.approx(1.6)


def test_mixer_inverts_2_11_when_unsaturated():
    d, tau, fmax = 0.21, 0.016, 11.0
    f = mix(16.0, 0.3, -0.2, 0.02, d, tau, fmax)
    f1, f2, f3, f4 = f
    assert sum(f) == pytest.approx(16.0)
    assert d * (f4 - f2) == pytest.approx(0.3)
    assert d * (f1 - f3) == pytest.approx(-0.2)
    assert tau * (f1 - f2 + f3 - f4) == pytest.approx(0.02)


def test_mixer_saturation_keeps_roll_pitch_and_sacrifices_yaw():
    d, tau, fmax = 0.21, 0.016, 5.0
    f = mix(18.0, 0.5, 0.0, 0.2, d, tau, fmax)
    assert all(0.0 <= x <= fmax for x in f)
    f1, f2, f3, f4 = f
    assert d * (f4 - f2) == pytest.approx(0.5)  # roll kept
    assert abs(tau * (f1 - f2 + f3 - f4)) < 0.2  # yaw cut


def test_rigid_body_torques_follow_2_11_sign_conventions():
    v = load_vehicle("pelican")
    b = RigidBody(v, G)
    # more thrust on rotor 4 (+y) -> positive roll rate about +x; rotors 1, 3 -> +z yaw torque
    b.f[:] = [4.0, 4.0, 4.0, 4.0]
    b.step(0.002, 1.0, (4.0, 3.9, 4.0, 4.1), (0.0, 0.0, 0.0))
    assert b.w[0] > 0 and abs(b.w[1]) < 1e-12
    b2 = RigidBody(v, G)
    b2.step(0.002, 1.0, (4.1, 4.0, 3.9, 4.0), (0.0, 0.0, 0.0))
    assert b2.w[1] > 0 and abs(b2.w[0]) < 1e-12
    b3 = RigidBody(v, G)
    b3.step(0.002, 1.0, (4.1, 3.9, 4.1, 3.9), (0.0, 0.0, 0.0))
    assert b3.w[2] > 0


def test_first_order_motor_lag():
    v = load_vehicle("pelican")
    b = RigidBody(v, G)
    h = 0.002
    a = b.motor_alpha(h)
    for _ in range(int(v.motor_tau_s / h)):
        b.step(h, a, (5.0, 5.0, 5.0, 5.0), (0.0, 0.0, 0.0))
    assert b.f[0] == pytest.approx(5.0 * (1 - math.exp(-1)), rel=1e-6)


@pytest.mark.parametrize("vehicle", ["pelican", "racer250"])
def test_attitude_controller_tracks_a_step(vehicle):
    sc = Scenario(vehicle=vehicle, start=StartConfig(mode="airborne", p_e_m=(0, 0, 20.0), yaw_deg=0.0),
                  wind=WindConfig(), disturbance=DisturbanceConfig(), target=TargetConfig(p0_e_m=(99.0, 0, 0)))
    w = World(sc, 1)
    tgt = Rotation.from_euler("ZYX", [40.0, 10.0, -15.0], degrees=True)
    err = []
    for _ in range(200):
        w.command_attitude(tgt, w.hover_thrust_norm)
        w.step(0.01)
        err.append(math.degrees((w.truth().R_e_q * tgt.inv()).magnitude()))
    assert err[-1] < 0.5  # settles within 2 s (yaw is the slow axis, as on PX4)
    assert min(i for i, e in enumerate(err) if e < 0.1 * err[0]) * 0.01 < 1.2  # 90 % in < 1.2 s (yaw-torque limited)


def test_yaw_rate_mode_integrates_the_rate_and_keeps_the_tilt():
    sc = Scenario(start=StartConfig(mode="airborne", p_e_m=(0, 0, 20.0), yaw_deg=0.0), wind=WindConfig(),
                  target=TargetConfig(p0_e_m=(99.0, 0, 0)))
    w = World(sc, 1)
    tilt = Rotation.from_euler("x", 5.0, degrees=True)
    for _ in range(300):
        w.command_attitude(tilt, w.hover_thrust_norm, yaw_rate_radps=0.5)
        w.step(0.01)
    R = w.truth().R_e_q
    assert w.truth().omega_q_radps[2] == pytest.approx(0.5, abs=0.02)
    yaw, _, roll = R.as_euler("ZYX")
    assert math.remainder(yaw - 1.5, 2 * math.pi) == pytest.approx(0.0, abs=0.1)  # 3 s at 0.5 rad/s
    assert math.degrees(roll) == pytest.approx(5.0, abs=0.5)


def test_bad_commands_are_ignored_not_crashing():
    ctl = AttitudeController(load_vehicle("pelican"))
    ctl.set_target((1.0, 0.0, 0.0, 0.0), 0.5)
    ctl.set_target((float("nan"), 0.0, 0.0, 0.0), 0.5)
    ctl.set_target((1.0, 0.0, 0.0, 0.0), float("inf"))
    ctl.set_target((0.0, 0.0, 0.0, 0.0), 0.5)
    assert ctl.q_sp == (1.0, 0.0, 0.0, 0.0) and ctl.thrust_norm == 0.5
    ctl.set_target((2.0, 0.0, 0.0, 0.0), 7.0)  # non-unit quaternion normalized, thrust clipped
    assert ctl.q_sp == (1.0, 0.0, 0.0, 0.0) and ctl.thrust_norm == 1.0
    w = World(Scenario(target=TargetConfig(p0_e_m=(99.0, 0, 0))), 0)
    with pytest.raises(ValueError, match="dt_s"):
        w.step(float("nan"))
    with pytest.raises(ValueError, match="dt_s"):
        w.step(-1.0)
    assert w.step(0.0) == []


def test_vehicle_config_errors(tmp_path):
    p = tmp_path / "v.yaml"
    p.write_text("mass_kg: 10.0\n")  # too heavy for the Pelican's rotors
    with pytest.raises(ValueError, match="exceeds max thrust"):
        load_vehicle(p).hover_thrust_norm(G)
    p.write_text("inertia_kgm2: [0.01, -0.01, 0.02]\n")
    with pytest.raises(ConfigError, match="inertia"):
        load_vehicle(p)
    p.write_text("mass_kg: 0.0\n")
    with pytest.raises(ConfigError, match="mass_kg"):
        load_vehicle(p)
    with pytest.raises(ConfigError, match="no such vehicle"):
        load_vehicle("blimp")
    assert dataclasses.is_dataclass(VehicleParams)


def test_bench_script_runs_and_prints_the_speedup_line():
    out = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "bench_sitl.py"), "--seconds", "1", "--repeat", "1"],
        capture_output=True, text=True, timeout=120, cwd=ROOT,
    )
    assert out.returncode == 0, out.stderr
    last = out.stdout.strip().splitlines()[-1]
    assert last.startswith("speedup: ") and last.endswith("x") and float(last[9:-1]) > 0


def test_command_attitude_q_is_the_same_as_command_attitude():
    sc = Scenario(start=StartConfig(mode="airborne", p_e_m=(0, 0, 20.0)), target=TargetConfig(p0_e_m=(99.0, 0, 0)),
                  duration_s=2.0)
    a, b = World(sc, 3), World(sc, 3)
    R = Rotation.from_euler("ZYX", [30.0, 5.0, -3.0], degrees=True)
    x, y, z, w_ = R.as_quat()
    for _ in range(50):
        a.command_attitude(R, 0.5, yaw_rate_radps=0.2)
        b.command_attitude_q((2 * w_, 2 * x, 2 * y, 2 * z), 0.5, yaw_rate_radps=0.2)  # non-unit: normalised
        a.step(0.02)
        b.step(0.02)
    assert np.array_equal(a.truth().p_e_m, b.truth().p_e_m)
    b.command_attitude_q((float("nan"), 0, 0, 0), 0.5)  # ignored
    assert b.ctl.q_sp == pytest.approx((w_, x, y, z))
    with pytest.raises(TypeError, match="Rotation"):
        a.command_attitude([1, 0, 0, 0], 0.5)
    assert not a.expired
    a.step(1.0)
    assert a.expired


def test_bad_initial_state_and_quaternion_are_refused_clearly():
    w = World(Scenario(target=TargetConfig(p0_e_m=(99.0, 0, 0))), 0)
    with pytest.raises(ValueError, match="non-finite"):
        w.set_initial_state(np.array([0.0, float("nan"), 1.0]))
    with pytest.raises(ValueError, match="quaternion"):
        w.command_attitude_q((1.0, 0.0, 0.0), 0.5)
    assert np.all(np.isfinite(w.truth().p_e_m))


def _mix_reference(uz, mx, my, mz, arm, tau, f_max):  # noqa: ANN001, ANN202 - the readable form of sitl.vehicle.mix
    a, b = mx / arm, my / arm
    c = mz / tau if tau > 0 else 0.0
    q = 0.25 * uz
    f1, f3, f4, f2 = q + 0.5 * b, q - 0.5 * b, q + 0.5 * a, q - 0.5 * a
    hi, lo = max(f1, f2, f3, f4), min(f1, f2, f3, f4)
    if hi - lo > f_max:
        s = f_max / (hi - lo)
        a *= s
        b *= s
        f1, f3, f4, f2 = q + 0.5 * b, q - 0.5 * b, q + 0.5 * a, q - 0.5 * a
        hi, lo = max(f1, f2, f3, f4), min(f1, f2, f3, f4)
    shift = f_max - hi if hi > f_max else (-lo if lo < 0.0 else 0.0)
    f1, f2, f3, f4 = f1 + shift, f2 + shift, f3 + shift, f4 + shift
    y = 0.25 * c
    if y > 0:
        y = min(y, f_max - max(f1, f3), min(f2, f4))
    elif y < 0:
        y = max(y, -min(f1, f3), max(f2, f4) - f_max)
    f1, f3, f2, f4 = f1 + y, f3 + y, f2 - y, f4 - y
    return tuple(min(max(f, 0.0), f_max) for f in (f1, f2, f3, f4))


def test_mix_is_its_builtin_min_max_form_bit_for_bit():
    # mix writes min()/max() out as comparisons (speed); it must stay the same function,
    # including the sign of zero and NaN / inf propagation
    import random
    import struct

    rnd = random.Random(11)
    special = [0.0, -0.0, 1.0, -1.0, 5.5, 1e-300, float("nan"), float("inf"), -float("inf")]

    def pick(scale: float) -> float:
        return rnd.choice(special) if rnd.random() < 0.15 else rnd.uniform(-scale, scale)

    def bits(t) -> tuple:  # noqa: ANN001
        return tuple(struct.pack("<d", x) for x in t)

    for _ in range(20000):
        args = (rnd.choice([pick(30.0), rnd.uniform(0.0, 40.0)]), pick(3.0), pick(3.0), pick(0.5), 0.21,
                rnd.choice([0.016, 0.0]), rnd.choice([5.5, 11.0, 0.0]))
        assert bits(mix(*args)) == bits(_mix_reference(*args)), args
