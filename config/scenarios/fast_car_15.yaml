# Issue 12 fast cars: the fast racer lands on a car roof (1.5 m deck, 1.4 m up) driving straight at 15 m/s,
# crossing 40 m ahead; wind 3 m/s + Dryden gusts.  Fly with lander_racer_fast: fast_car_15@lander_racer_fast.
name: fast_car_15
description: racer_fast, car roof at 15 m/s, wind 3 m/s + gusts
duration_s: 150
vehicle: racer_fast
start: {mode: airborne, p_e_m: [0, 0, 10], yaw_deg: 90}
wind: {base_e_mps: [2.1, -2.1, 0.0], w20_mps: 3.0, altitude_m: 10}
target: {motion: straight, p0_e_m: [-20, 40, 0], heading_deg: 0, speed_mps: 15.0, deck_height_m: 1.4, deck_size_m: 1.5}
disturbance: {force_sigma_n: 0.1, torque_sigma_nm: 0.002}
