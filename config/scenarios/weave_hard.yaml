# Issue 11: the thesis world (thesis.yaml: wind, gusts, sensors) with a manoeuvring target: weaves +-3.65 m at a 12 s period while driving 2 m/s (peak lateral accel 1.0 m/s^2).
name: weave_hard
description: target weaving +-3.65 m / 12 s at 2 m/s (1.0 m/s^2 peak lateral)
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
  motion: weave
  speed_mps: 2.0
  weave_amp_m: 3.65
  weave_period_s: 12.0
  p0_e_m: [60, 35, 0]
  heading_deg: 90
  deck_height_m: 0.3
  deck_size_m: 1.0
  gps: {rate_hz: 10, bias_sigma_m: [2.0, 2.0, 3.0], bias_tau_s: 120}
