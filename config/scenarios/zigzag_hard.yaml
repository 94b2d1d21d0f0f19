# Issue 11: the thesis world (thesis.yaml: wind, gusts, sensors) with a manoeuvring target: zig-zags +-45 deg every 8 s at 3 m/s, turning at 30 deg/s (1.6 m/s^2 in the turns).
name: zigzag_hard
description: target zig-zag +-45 deg / 8 s at 3 m/s, 30 deg/s turns
duration_s: 240
camera: thesis65
camera_rate_hz: 20
start: {mode: airborne, p_e_m: [0, 0, 10], yaw_deg: 90}
wind: {base_e_mps: [3.0, -4.0, 0.2], w20_mps: 5.0, altitude_m: 10}
sensors:
  gps: {rate_hz: 10, bias_sigma_m: [2.0, 2.0, 3.0], bias_tau_s: 120}
  mag: {rate_hz: 50, bias_sigma_rad: 0.12, noise_rad: 0.02}
disturbance: {force_sigma_n: 0.2, torque_sigma_nm: 0.005}
target:
  motion: zigzag
  speed_mps: 3.0
  zigzag_deg: 45.0
  zigzag_period_s: 8.0
  turn_rate_dps: 30.0
  manoeuvre_t_s: 10.0
  p0_e_m: [60, 35, 0]
  heading_deg: 90
  deck_height_m: 0.3
  deck_size_m: 1.0
  gps: {rate_hz: 10, bias_sigma_m: [2.0, 2.0, 3.0], bias_tau_s: 120}
