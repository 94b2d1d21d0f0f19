"""Issue 12: the simulated world as it really is, against what the user configured.

The airframes beside the Pelican, the mismatch keys of a scenario (vehicle_scale, an accelerometer
bias, the IMU mounted off the thrust axes = a tilt estimate that is off, the camera mounted off its
configured rotation), and ``extends:`` so each mismatch row is the thesis world plus one line.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from config.loader import ConfigError
from guidance.params import load_lander_config
from sitl.autopilot import Autopilot
from sitl.scenario import load_scenario
from sitl.vehicle import load_vehicle, scaled_vehicle
from sitl.world import World

G = 9.80665


def _grav_q(q) -> np.ndarray:
    w, x, y, z = q
    return np.array((2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)))


def _angle_deg(q_a, q_b) -> float:
    return math.degrees(math.acos(float(np.clip(_grav_q(q_a) @ _grav_q(q_b), -1.0, 1.0))))


# ---------------------------------------------------------------- extends
def test_lander_config_extends_keeps_the_base_gains_and_overrides_only_what_it_lists():
    base, light = load_lander_config("lander_tuned"), load_lander_config("lander_light500")
    assert light.vehicle.mass_kg == 0.5 and light.vehicle.hover_thrust_init == 0.44
    assert light.vehicle.max_tilt_deg == base.vehicle.max_tilt_deg  # merged key by key, not replaced
    for section in ("relative", "height", "acquisition", "rendezvous", "wind"):
        assert getattr(light, section) == getattr(base, section), section  # one set of gains
    # tracking: the gains too; only the gear-height reference differs (docs/landing-core.md)
    assert light.tracking.touchdown_height_m == 0.06
    assert dataclasses.replace(light.tracking, touchdown_height_m=base.tracking.touchdown_height_m) == base.tracking


def test_extends_errors_name_the_file_and_the_key(tmp_path):
    missing = tmp_path / "a.yaml"
    missing.write_text("extends: no_such_lander\nvehicle: {mass_kg: 1.0}\n")
    with pytest.raises(ConfigError, match=r"a\.yaml.*extends.*no_such_lander"):
        load_lander_config(missing)
    (tmp_path / "b.yaml").write_text("extends: c\n")
    (tmp_path / "c.yaml").write_text("extends: b\n")
    with pytest.raises(ConfigError, match="cycle"):
        load_lander_config(tmp_path / "b.yaml")
    bad = tmp_path / "d.yaml"
    bad.write_text("extends: lander_tuned\nvehicle: {mass_kg: -1}\n")
    with pytest.raises(ConfigError, match="mass_kg"):
        load_lander_config(bad)


def test_scenario_extends_takes_its_own_name_and_the_base_world():
    base, sc = load_scenario("thesis"), load_scenario("mismatch_drag_double")
    assert sc.name == "mismatch_drag_double" and sc.vehicle_scale.drag == 2.0
    assert sc.wind == base.wind and sc.target == base.target and sc.sensors == base.sensors


# ---------------------------------------------------------------- airframes
@pytest.mark.parametrize("name", ["light500", "racer_fast"])
def test_new_airframes_hover_and_fly_their_documented_top_speed(name):
    v = load_vehicle(name)
    h = v.hover_thrust_norm(G)
    assert 0.2 < h < 0.6
    # steady airspeed at the 40 deg tilt limit: total drag = m g tan(40)
    f = v.mass_kg * G * math.tan(math.radians(40.0))
    mu_q, mu_l = v.drag_trans[0], v.drag_linear[0]
    v_max = (-mu_l + math.sqrt(mu_l * mu_l + 4.0 * mu_q * f)) / (2.0 * mu_q)
    assert v_max > (14.0 if name == "light500" else 22.0)  # racer: a 20 m/s car with wind to spare


def test_light500_drag_is_mostly_linear_at_landing_speeds():
    v = load_vehicle("light500")
    at_5 = (v.drag_linear[0] * 5.0, v.drag_trans[0] * 25.0)
    assert at_5[0] > 2.0 * at_5[1]


# ---------------------------------------------------------------- vehicle_scale
def test_vehicle_scale_changes_the_true_airframe_only():
    sc = load_scenario("mismatch_mass_heavy")
    w = World(sc, 1)
    pel = load_vehicle("pelican")
    assert w.vehicle.mass_kg == pytest.approx(1.25 * pel.mass_kg)
    assert w.vehicle.inertia_kgm2[0] == pytest.approx(1.25 * pel.inertia_kgm2[0])
    assert w.hover_thrust_norm > pel.hover_thrust_norm(G) + 0.03
    d = scaled_vehicle(pel, drag=2.0)
    assert d.drag_trans == tuple(2.0 * c for c in pel.drag_trans) and d.mass_kg == pel.mass_kg
    assert scaled_vehicle(pel) is pel


def _roll_step_63_time_s(scale: float) -> float:
    """Time for the true roll to reach 63 % of a 10 deg attitude step (the loop's time constant)."""
    sc = load_scenario("hover").with_settings({"vehicle_scale.attitude_tau": scale, "disturbance.force_sigma_n": 0.0,
                                               "disturbance.torque_sigma_nm": 0.0, "wind.w20_mps": 0.0,
                                               "wind.base_e_mps": [0.0, 0.0, 0.0]})
    w = World(sc, 1)
    w.set_initial_state(np.array([0.0, 0.0, 10.0]), motors_on=True)
    q_sp = Rotation.from_euler("x", 10.0, degrees=True)
    t0 = w.t_s
    while w.t_s - t0 < 2.0:
        w.command_attitude(q_sp, w.hover_thrust_norm)
        w.step(0.004)
        roll = math.degrees(w.truth().R_e_q.as_euler("ZYX")[2])
        if roll >= 6.3:
            return w.t_s - t0
    return math.inf


def test_attitude_tau_scale_slows_and_speeds_the_attitude_loop():
    t1, t2, th = _roll_step_63_time_s(1.0), _roll_step_63_time_s(2.0), _roll_step_63_time_s(0.5)
    assert t2 > 1.5 * t1 and th < 0.85 * t1 and math.isfinite(t2)


# ---------------------------------------------------------------- IMU
def _hover_readings(settings: dict, n: int = 2000) -> np.ndarray:
    sc = load_scenario("hover").with_settings({**settings, "sensors.imu.accel_noise_mps2": 0.0,
                                               "disturbance.force_sigma_n": 0.0, "disturbance.torque_sigma_nm": 0.0,
                                               "wind.w20_mps": 0.0, "wind.base_e_mps": [0.0, 0.0, 0.0]})
    w = World(sc, 1)
    w.set_initial_state(np.array([0.0, 0.0, 5.0]), motors_on=True)
    acc = []
    while len(acc) < n:
        w.command_attitude(Rotation.identity(), w.hover_thrust_norm)
        acc += [r.accel_q_mps2 for r in w.step(0.02) if type(r).__name__ == "ImuReading"]
    return np.array(acc[200:n])


def test_accelerometer_bias_is_added_in_imu_axes():
    a0 = _hover_readings({}).mean(axis=0)
    a1 = _hover_readings({"sensors.imu.accel_bias_mps2": [0.2, -0.1, 0.3]}).mean(axis=0)
    assert a1 - a0 == pytest.approx([0.2, -0.1, 0.3], abs=0.01)


def test_imu_mount_error_makes_the_autopilot_tilt_estimate_off_by_it():
    """The IMU board 2 deg off in roll: the autopilot levels the IMU, so the vehicle's body really
    leans ~2 deg while the estimate it reports (ATTITUDE) says level-ish, and the difference between
    reported and true tilt is the mount error."""
    errs = []
    for mount in ([0.0, 0.0, 0.0], [2.0, 0.0, 0.0]):
        sc = load_scenario("thesis").with_settings({"sensors.imu.mount_error_deg": mount})
        w = World(sc, 1)
        ap = Autopilot(w, "px4")
        ap.step(25.0)  # holding on its own estimate, GPS-aided tilt converged
        e = [(_angle_deg(ap.nav_est.q, tuple(float(v) for v in w.body.q))) for _ in range(20) if ap.step(0.1) or True]
        errs.append(float(np.median(e)))
    assert errs[0] < 0.8
    assert 1.4 < errs[1] < 2.6


# ---------------------------------------------------------------- camera mount
def test_camera_mount_error_turns_the_world_camera_not_the_configured_one():
    from harness.camera import HarnessCamera

    sc = load_scenario("mismatch_mount_2deg")
    w = World(sc, 1)
    cam = HarnessCamera("synthetic", sc, w, np.random.default_rng(0))
    ang = math.degrees((cam.R_q_c_cfg.inv() * cam.R_q_c).magnitude())
    assert ang == pytest.approx(math.degrees(Rotation.from_euler("xyz", [1.5, 1.5, 0.5], degrees=True).magnitude()), abs=1e-6)
    assert 2.0 < ang < 2.4
    plain = HarnessCamera("synthetic", load_scenario("thesis"), World(load_scenario("thesis"), 1), np.random.default_rng(0))
    assert plain.R_q_c is plain.R_q_c_cfg
