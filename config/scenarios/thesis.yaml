# The thesis simulation world (4.3.1): vehicle armed and holding at 10 m, about 70 m from a
# target driving an arc; wind [3, -4, 0.2] m/s plus Dryden gusts; GPS bias walking to ~5 m at 10 Hz;
# 65 deg camera at 20 Hz; Gaussian disturbance force and torque (2.5)-(2.6).
name: thesis
description: thesis 4.3.1 - airborne at 10 m, ~70 m from a target on an arc, wind [3,-4,0.2] + Dryden
duration_s: 240
camera: thesis65
camera_rate_hz: 20
start: {mode: airborne, p_e_m: [0, 0, 10], yaw_deg: 90}
wind: {base_e_mps: [3.0, -4.0, 0.2], w20_mps: 5.0, altitude_m: 10}
target:
  motion: arc
  p0_e_m: [60, 35, 0]
  heading_deg: 90
  speed_mps: 1.5
  turn_rate_dps: 2.0
  deck_height_m: 0.3
  deck_size_m: 1.0
  gps: {rate_hz: 10, bias_sigma_m: [2.0, 2.0, 3.0], bias_tau_s: 120}
sensors:
  gps: {rate_hz: 10, bias_sigma_m: [2.0, 2.0, 3.0], bias_tau_s: 120}
  mag: {rate_hz: 50, bias_sigma_rad: 0.12, noise_rad: 0.02}   # Table 4.2: magnetometer yaw RMS 6.9 deg
disturbance: {force_sigma_n: 0.2, torque_sigma_nm: 0.005}
