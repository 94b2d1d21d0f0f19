"""sitl's touchdown in the accelerometer: the IMU samples of the 40 ms after contact read the
deceleration on top of the normal force, so their integral is the velocity the contact took away.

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
    spikes = np.flatnonzero(az - g > 3.0)
    dt_imu = float(np.median(np.diff(t)))
    # the impact lasts tens of ms (gear and feet), a whole number of IMU periods, right after contact
    assert 1 <= len(spikes) and np.all(np.diff(spikes) == 1) and len(spikes) * dt_imu <= 0.05, (spikes, az)
    # its excess over gravity integrates to the velocity the contact stopped (+ IMU noise)
    dv = float(np.sum(az[spikes] - g)) * dt_imu
    assert abs(dv - (-vz_before)) < 0.03, (dv, vz_before)
    # an autopilot's 50 Hz stream of the same samples (every 5th at 250 Hz) integrates about the same
    step = max(1, int(round(0.02 / dt_imu)))
    picked = [i for i in range(0, len(az), step)]
    dv50 = sum(az[i] - g for i in picked if spikes[0] <= i <= spikes[-1]) * step * dt_imu
    assert abs(dv50 - (-vz_before)) < 0.5 * -vz_before, (dv50, vz_before)
    # after it: at rest, the normal force only (+ noise)
    assert np.all(np.abs(az[spikes[-1] + 1:] - g) < 0.5), az[spikes[-1] + 1:]
    # and before it, falling with the motors off: about 0 g
    assert np.all(np.abs(az[:spikes[0]]) < 0.5), az[:spikes[0]]


def test_a_world_that_starts_on_the_ground_feels_no_impact():
    sc = load_scenario("stationary")
    w = World(sc, 1)
    w.set_initial_state(np.array([30.0, 30.0, 0.0]), motors_on=False)
    az = [r.accel_q_mps2[2] for r in w.step(0.2) if type(r).__name__ == "ImuReading"]
    assert az and all(abs(a - 9.80665) < 0.5 for a in az), az


def test_a_vehicle_that_lifts_off_again_at_once_still_feels_the_impact():
    """A vehicle tilted into a strong wind is levelled by the deck and its thrust, now straight up, lifts
    it off again within a physics step or two: the deck still stopped its descent, so the accelerometer
    must still feel the impact (it did only while in contact, so the Lander's impact evidence,
    guidance/impact.py, never saw such a touchdown)."""
    sc = load_scenario("stationary")
    w = World(sc, 1)
    gear = w.vehicle.gear_height_m
    w.set_initial_state(np.array([30.0, 30.0, gear + 0.8]), np.array([0.0, 0.0, -0.5]), Rotation.identity(),
                        motors_on=True)
    w.command_attitude(Rotation.identity(), w.hover_thrust_norm)
    assert abs(w.feet_clearance_m() - 0.8) < 1e-6  # the harness's lift-off score reads this
    imu, contact_steps, boosted = [], 0, False
    for _ in range(3000):
        if not boosted and w.body.p[2] - gear < 0.012:  # just above: thrust up, so it rises again at once
            w.command_attitude(Rotation.identity(), min(1.0, 1.5 * w.hover_thrust_norm))
            boosted = True
        imu += [r for r in w.step(0.002) if type(r).__name__ == "ImuReading"]
        contact_steps += bool(w.contact)
        if w.touchdown is not None and w.t_s > w.touchdown.t_s + 0.1:
            break
    td = w.touchdown
    assert td is not None and td.vz_mps < -0.3, td
    assert contact_steps <= 3 and not w.contact and w.body.v[2] > 0.0, (contact_steps, w.body.v)  # off again at once
    assert w.feet_clearance_m() > 0.0
    t = np.array([r.t_s for r in imu])
    az = np.array([r.accel_q_mps2[2] for r in imu])
    dt_imu = float(np.median(np.diff(t)))
    before = az[(t > td.t_s - 0.02) & (t <= td.t_s)]
    win = (t > td.t_s) & (t <= td.t_s + 0.05)
    # the samples of the impact read its deceleration on top of the thrust's specific force (the one
    # just before contact, the rotors' spin-up to 1.5 x hover going on: a conservative base)
    dv = float(np.sum(az[win] - before.max())) * dt_imu
    assert dv > 0.6 * -td.vz_mps, (dv, td.vz_mps, before, az[win])
