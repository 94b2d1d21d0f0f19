# Short end-to-end world for tests/test_e2e_*.py (real time, so every second counts):
# the vehicle is armed and holding at 6 m almost above a target that drives a slow arc,
# with wind and Dryden gusts (milder than the thesis world, the same kind).  The pad is in
# view from the start, so a landing takes ~20-30 s instead of the thesis's minutes.
name: e2e_arc
description: e2e tests - holding at 6 m near a target on a slow arc, wind [1.5,-2,0.1] + Dryden
duration_s: 120
camera: thesis65
camera_rate_hz: 20
start: {mode: airborne, p_e_m: [0, 0, 6], yaw_deg: 90}
wind: {base_e_mps: [1.5, -2.0, 0.1], w20_mps: 3.0, altitude_m: 6}
target:
  motion: arc
  p0_e_m: [0.6, 0.3, 0]
  heading_deg: 90
  speed_mps: 0.5
  turn_rate_dps: 2.0
  deck_height_m: 0.3
  deck_size_m: 2.5
  gps: {rate_hz: 10}
disturbance: {force_sigma_n: 0.1, torque_sigma_nm: 0.002}
