"""sitl's touchdown in the accelerometer: the IMU sample of the contact's IMU period reads the
deceleration on top of the normal force, so its integral is the velocity the contact took away.

Without it the world stopped the body at contact but its IMU felt nothing, so the simulated
autopilot's velocity estimate (accelerometer-driven, sitl/autopilot/nav.py) coasted on at the descent
rate for a second or more, and its land detector and the Lander's stall rule waited for it: in 10 of
93 lockstep landings the Lander declared nothing within 1.5 s of contact, and after final_timeout_s
it climbed off the deck to re-acquire (issue 12, "touchdown from what real autopilots use: the
accelerometer's contact spike").
"""

import numpy as np
from scipy.spatial.transform import Rotation

from sitl.scenario import load_scenario
from sitl.world import World


def _drop_onto_the_ground(vz_mps: float):
    """Motors off 2 cm above the ground, falling at ``vz_mps``: (world, IMU readings, the body's vertical
    velocity just before contact)."""
    sc = load_scenario("stationary")
    w = World(sc, 1)
    gear = w.vehicle.gear_height_m
    w.set_initial_state(np.array([30.0, 30.0, gear + 0.02]), np.array([0.0, 0.0, vz_mps]), Rotation.identity(),
                        motors_on=False)
    imu, vz_before = [], None
    for _ in range(200):
        v = float(w.body.v[2])
        imu += [r for r in w.step(0.002) if type(r).__name__ == "ImuReading"]
        if w.contact:
            vz_before = v
            break
    imu += [r for r in w.step(0.1) if type(r).__name__ == "ImuReading"]
    return w, imu, vz_before


def test_the_contact_shows_in_the_accelerometer_and_integrates_to_the_velocity_it_took_away():
    w, imu, vz_before = _drop_onto_the_ground(-0.5)
    assert w.contact == "ground" and vz_before is not None and vz_before < -0.5
    g = 9.80665
    az = np.array([r.accel_q_mps2[2] for r in imu])
    t = np.array([r.t_s for r in imu])
    spikes = np.flatnonzero(az - g > 5.0)
    assert len(spikes) == 1, az  # one sample carries the impact
    dt_imu = float(np.median(np.diff(t)))
    # its excess over gravity, over one IMU period, is the velocity the contact stopped (+ IMU noise)
    dv = (az[spikes[0]] - g) * dt_imu
    assert abs(dv - (-vz_before)) < 0.02, (dv, vz_before)
    # after it: at rest, the normal force only (+ noise)
    assert np.all(np.abs(az[spikes[0] + 1:] - g) < 0.5), az[spikes[0] + 1:]
    # and before it, falling with the motors off: about 0 g
    assert np.all(np.abs(az[:spikes[0]]) < 0.5), az[:spikes[0]]


def test_a_world_that_starts_on_the_ground_feels_no_impact():
    sc = load_scenario("stationary")
    w = World(sc, 1)
    w.set_initial_state(np.array([30.0, 30.0, 0.0]), motors_on=False)
    az = [r.accel_q_mps2[2] for r in w.step(0.2) if type(r).__name__ == "ImuReading"]
    assert az and all(abs(a - 9.80665) < 0.5 for a in az), az
