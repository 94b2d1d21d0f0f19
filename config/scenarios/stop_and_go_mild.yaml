# Issue 11: the thesis world (thesis.yaml: wind, gusts, sensors) with a manoeuvring target: drives 3 m/s for 8 s, brakes at 1 m/s^2 to a stand, stands 4 s, pulls away at 1 m/s^2, again.
name: stop_and_go_mild
description: target stop-and-go 3 m/s, 1 m/s^2, 4 s stands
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
  motion: stop_and_go
  speed_mps: 3.0
  accel_mps2: 1.0
  hold_s: 8.0
  stop_s: 4.0
  manoeuvre_t_s: 10.0
  p0_e_m: [60, 35, 0]
  heading_deg: 90
  deck_height_m: 0.3
  deck_size_m: 1.0
  gps: {rate_hz: 10, bias_sigma_m: [2.0, 2.0, 3.0], bias_tau_s: 120}
