"""World physics: free fall, hover, held tilt, drag terminal velocity, ground contact (thesis 2.5-2.16)."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sitl.scenario import DisturbanceConfig, Scenario, StartConfig, TargetConfig, WindConfig, load_scenario
from sitl.vehicle import load_vehicle
from sitl.world import World

G = 9.80665


def calm(**kw) -> Scenario:
    """Airborne, no wind, no disturbance, pad far away."""
    base = dict(
        start=StartConfig(mode="airborne", p_e_m=(0.0, 0.0, 50.0), yaw_deg=0.0),
        wind=WindConfig(),
        disturbance=DisturbanceConfig(),
        target=TargetConfig(p0_e_m=(500.0, 500.0, 0.0)),
    )
    base.update(kw)
    return Scenario(**base)


def test_free_fall_accelerates_at_g():
    w = World(calm(start=StartConfig(mode="airborne", p_e_m=(0, 0, 100.0))), seed=1)
    w.command_motors_off()
    w.step(0.3)  # motors spin down (first-order lag, tau 50 ms)
    tr0 = w.truth()
    w.step(0.2)
    tr1 = w.truth()
    # gravity minus the (still small) drag of (2.13) at this speed
    assert tr1.a_e_mps2[2] == pytest.approx(-G + 0.15 * tr1.v_e_mps[2] ** 2 / 1.6, abs=0.03)
    dv = tr1.v_e_mps[2] - tr0.v_e_mps[2]
    v_mid = 0.5 * (tr1.v_e_mps[2] + tr0.v_e_mps[2])
    assert dv / 0.2 == pytest.approx(-G + 0.15 * v_mid**2 / 1.6, rel=0.01)
    assert abs(tr1.v_e_mps[0]) < 1e-9 and abs(tr1.v_e_mps[1]) < 1e-9


def test_free_fall_without_drag_is_exact():
    veh = load_vehicle("pelican")
    import dataclasses

    veh = dataclasses.replace(veh, drag_trans=(0.0, 0.0, 0.0))
    w = World(calm(start=StartConfig(mode="airborne", p_e_m=(0, 0, 100.0))), seed=1, vehicle=veh)
    w.command_motors_off()
    w.body.f[:] = [0.0] * 4
    w.step(2.0)
    tr = w.truth()
    assert tr.v_e_mps[2] == pytest.approx(-G * 2.0, rel=1e-9)
    assert tr.p_e_m[2] == pytest.approx(100.0 - 0.5 * G * 4.0, rel=1e-9)


def test_hover_thrust_holds_altitude_30s():
    w = World(calm(start=StartConfig(mode="airborne", p_e_m=(0, 0, 10.0), yaw_deg=30.0)), seed=3)
    level = Rotation.from_euler("z", 30.0, degrees=True)
    zs = []
    for _ in range(1500):
        w.command_attitude(level, w.hover_thrust_norm)
        w.step(0.02)
        zs.append(w.truth().p_e_m[2])
    assert max(abs(z - 10.0) for z in zs) < 0.05
    assert w.t_s == pytest.approx(30.0)


def test_hover_thrust_follows_thrust_map():
    veh = load_vehicle("pelican")
    # (4.1) at the hover command gives the weight
    c = veh.hover_thrust_norm(G)
    assert 23.133 * c * c + 21.646 * c - 0.492 == pytest.approx(1.6 * G, rel=1e-9)
    assert 0.45 < c < 0.53


@pytest.mark.parametrize("tilt_deg, axis", [(10.0, "pitch"), (15.0, "roll")])
def test_held_tilt_gives_expected_horizontal_acceleration(tilt_deg, axis):
    import dataclasses

    # drag off: its effect is checked by the terminal-velocity test
    veh = dataclasses.replace(load_vehicle("pelican"), drag_trans=(0.0, 0.0, 0.0))
    w = World(calm(), seed=2, vehicle=veh)
    th = math.radians(tilt_deg)
    # pitch about body y (FLU): nose down -> accelerate forward (+x east at yaw 0)
    R = Rotation.from_euler("y", th) if axis == "pitch" else Rotation.from_euler("x", th)
    thrust_n = veh.mass_kg * G / math.cos(th)  # level-altitude thrust at this tilt
    c = veh.thrust_norm_for(thrust_n)
    for _ in range(50):  # settle the attitude (1 s)
        w.command_attitude(R, c)
        w.step(0.02)
    tr = w.truth()
    assert tr.R_e_q.magnitude() == pytest.approx(th, abs=math.radians(0.3))
    v0 = tr.v_e_mps.copy()
    w.step(0.5)
    tr = w.truth()
    a_h = (tr.v_e_mps - v0) / 0.5
    expected = G * math.tan(th)
    # small drag correction at the current airspeed
    if axis == "pitch":
        assert a_h[0] == pytest.approx(expected, rel=0.05)
        assert abs(a_h[1]) < 0.05
    else:  # roll right-wing-up about +x tilts thrust toward -y
        assert -a_h[1] == pytest.approx(expected, rel=0.05)
        assert abs(a_h[0]) < 0.05
    assert abs(tr.v_e_mps[2]) < 0.1


def test_terminal_velocity_matches_drag_model():
    veh = load_vehicle("pelican")
    w = World(calm(start=StartConfig(mode="airborne", p_e_m=(0, 0, 3000.0))), seed=4)
    w.command_motors_off()
    w.step(15.0)
    v_t = math.sqrt(veh.mass_kg * G / veh.drag_trans[2])  # (2.13): mu_z v^2 = m g
    assert w.truth().v_e_mps[2] == pytest.approx(-v_t, rel=0.01)


def test_same_seed_identical_truth_different_seed_differs():
    sc = load_scenario("thesis")

    def run(seed):
        w = World(sc, seed)
        out = []
        for _ in range(100):
            w.command_attitude(Rotation.from_euler("z", 90, degrees=True), w.hover_thrust_norm)
            r = w.step(0.02)
            out.append(np.concatenate([w.truth().p_e_m, w.truth().R_e_q.as_quat()]))
        return np.array(out), r

    a, ra = run(7)
    b, rb = run(7)
    c, _ = run(8)
    assert np.array_equal(a, b)
    assert [type(x).__name__ for x in ra] == [type(x).__name__ for x in rb]
    assert not np.array_equal(a, c)


def test_step_size_does_not_change_the_world():
    sc = load_scenario("thesis")
    w1, w2 = World(sc, 5), World(sc, 5)
    R = Rotation.from_euler("z", 90, degrees=True)
    w1.command_attitude(R, w1.hover_thrust_norm)
    w2.command_attitude(R, w2.hover_thrust_norm)
    n1 = sum(len(w1.step(0.02)) for _ in range(100))
    n2 = sum(len(w2.step(0.004)) for _ in range(500))
    assert n1 == n2
    assert np.array_equal(w1.truth().p_e_m, w2.truth().p_e_m)


def test_optional_linear_rotor_drag_sets_a_linear_terminal_velocity():
    import dataclasses

    veh = dataclasses.replace(load_vehicle("pelican"), drag_trans=(0.0, 0.0, 0.0), drag_linear=(0.4, 0.4, 0.5))
    w = World(calm(start=StartConfig(mode="airborne", p_e_m=(0, 0, 3000.0))), seed=4, vehicle=veh)
    w.command_motors_off()
    w.step(30.0)
    assert w.truth().v_e_mps[2] == pytest.approx(-veh.mass_kg * G / 0.5, rel=0.01)


def test_identical_truth_in_a_fresh_process_with_another_hash_seed():
    """Campaigns run seeds on other processes / machines: nothing may depend on hash order or state."""
    import os
    import subprocess
    import sys

    code = (
        "from sitl.scenario import load_scenario; from sitl.world import World; "
        "from scipy.spatial.transform import Rotation as R; w = World(load_scenario('thesis'), 11); "
        "[ (w.command_attitude(R.from_euler('z', 90, degrees=True), w.hover_thrust_norm), w.step(0.02)) for _ in range(100)]; "
        "print(repr(w.truth().p_e_m.tolist()))"
    )
    env = dict(os.environ, PYTHONHASHSEED="12345")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, env=env)
    assert out.returncode == 0, out.stderr
    w = World(load_scenario("thesis"), 11)
    for _ in range(100):
        w.command_attitude(Rotation.from_euler("z", 90, degrees=True), w.hover_thrust_norm)
        w.step(0.02)
    assert out.stdout.strip() == repr(w.truth().p_e_m.tolist())


def test_wind_drags_a_level_vehicle_as_2_13_predicts():
    """Quadratic drag on the air-relative velocity: m dv_rel/dt = -mu v_rel^2 -> v_rel = v0 / (1 + mu v0 t / m)."""
    w = World(calm(wind=WindConfig(base_e_mps=(5.0, 0.0, 0.0))), seed=1)
    level = Rotation.identity()
    for _ in range(500):
        w.command_attitude(level, w.hover_thrust_norm)
        w.step(0.02)
    v_rel = 5.0 / (1.0 + 0.10 * 5.0 * 10.0 / 1.6)
    tr = w.truth()
    assert tr.v_e_mps[0] == pytest.approx(5.0 - v_rel, abs=0.01)
    assert abs(tr.v_e_mps[1]) < 1e-6 and abs(tr.p_e_m[2] - 50.0) < 0.05


def test_500hz_physics_is_converged():
    """A 5 s manoeuvre at the default 500 Hz ends within 1 cm of the same flight at 2000 Hz."""
    end = {}
    for rate in (500.0, 2000.0):
        w = World(calm(physics_rate_hz=rate), 1)
        for i in range(250):
            tgt = Rotation.from_euler("ZYX", [20 * math.sin(i / 20), 10 * math.sin(i / 7), 8 * math.cos(i / 11)],
                                      degrees=True)
            w.command_attitude(tgt, w.hover_thrust_norm * 1.05)
            w.step(0.02)
        end[rate] = w.truth().p_e_m
    assert np.linalg.norm(end[2000.0] - np.array([0.0, 0.0, 50.0])) > 3.0  # it did move
    assert np.linalg.norm(end[500.0] - end[2000.0]) < 0.01


def test_rotational_drag_spins_down_as_2_14_predicts():
    """J dw/dt = -mu^r w|w| with the rotors stopped -> w(t) = w0 / (1 + mu w0 t / J)."""
    veh = load_vehicle("pelican")
    w = World(calm(start=StartConfig(mode="airborne", p_e_m=(0, 0, 500.0))), seed=1)
    w.set_initial_state(np.array([0.0, 0.0, 500.0]), omega_q_radps=np.array([0.0, 0.0, 5.0]), motors_on=False)
    w.step(1.0)
    jz, mu = veh.inertia_kgm2[2], veh.drag_rot[2]
    assert w.truth().omega_q_radps[2] == pytest.approx(5.0 / (1.0 + mu * 5.0 * 1.0 / jz), rel=1e-3)
    # and about x with the gyroscopic term absent (single-axis spin)
    w.set_initial_state(np.array([0.0, 0.0, 500.0]), omega_q_radps=np.array([-3.0, 0.0, 0.0]), motors_on=False)
    t0 = w.t_s
    w.step(0.5)
    jx, mux = veh.inertia_kgm2[0], veh.drag_rot[0]
    assert w.truth().omega_q_radps[0] == pytest.approx(-3.0 / (1.0 + mux * 3.0 * (w.t_s - t0) / jx), rel=1e-3)


def test_torque_free_tumble_conserves_angular_momentum_and_energy():
    """(2.16) with no torques: J dw/dt = -w x J w keeps R J w (in E) and w.J.w / 2 constant."""
    import dataclasses

    veh = dataclasses.replace(load_vehicle("pelican"), drag_rot=(0.0, 0.0, 0.0), inertia_kgm2=(0.03, 0.05, 0.09))
    w = World(calm(start=StartConfig(mode="airborne", p_e_m=(0, 0, 500.0))), seed=1, vehicle=veh)
    w.set_initial_state(np.array([0.0, 0.0, 500.0]), omega_q_radps=np.array([2.0, 0.5, 3.0]), motors_on=False)
    J = np.diag(veh.inertia_kgm2)

    def momentum():
        tr = w.truth()
        return tr.R_e_q.apply(J @ tr.omega_q_radps), 0.5 * tr.omega_q_radps @ J @ tr.omega_q_radps

    L0, E0 = momentum()
    w.step(2.0)
    L1, E1 = momentum()
    assert np.linalg.norm(w.truth().omega_q_radps - [2.0, 0.5, 3.0]) > 0.1  # it does precess
    assert np.linalg.norm(L1 - L0) / np.linalg.norm(L0) < 1e-4
    assert abs(E1 / E0 - 1.0) < 1e-4


def test_vehicle_yaw_is_the_heading_of_vehicle_pose():
    w = World(load_scenario("thesis"), 4)
    w.command_attitude(Rotation.from_euler("ZYX", [2.5, 0.2, -0.3]), w.hover_thrust_norm)
    w.step(1.5)  # the controller slews through the +-180 deg wrap
    for t in np.linspace(0.0, w.t_s, 57):
        R, _ = w.vehicle_pose(t)
        assert w.vehicle_yaw(t) == pytest.approx(R.as_euler("ZYX")[0], abs=1e-12)
    with pytest.raises(ValueError):
        w.vehicle_yaw(w.t_s + 1.0)
