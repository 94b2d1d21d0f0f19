# Issue 11: the thesis world (thesis.yaml) with every camera capture stamp early by 20 ms (+-5 ms jitter):
# what a camera delay configured wrongly by that much does (the thesis tuned it by hand, 4.2.3).
name: stamp_early_20
description: thesis world, capture stamps early by 20 ms +- 5 ms
duration_s: 240
camera: thesis65
camera_rate_hz: 20
start: {mode: airborne, p_e_m: [0, 0, 10], yaw_deg: 90}
wind: {base_e_mps: [3.0, -4.0, 0.2], w20_mps: 5.0, altitude_m: 10}
sensors:
  gps: {rate_hz: 10, bias_sigma_m: [2.0, 2.0, 3.0], bias_tau_s: 120}
  mag: {rate_hz: 50, bias_sigma_rad: 0.12, noise_rad: 0.02}
disturbance: {force_sigma_n: 0.2, torque_sigma_nm: 0.005}
camera_stamp_offset_s: -0.02
camera_stamp_jitter_s: 0.005
target:
  motion: arc
  p0_e_m: [60, 35, 0]
  heading_deg: 90
  speed_mps: 1.5
  turn_rate_dps: 2.0
  deck_height_m: 0.3
  deck_size_m: 1.0
  gps: {rate_hz: 10, bias_sigma_m: [2.0, 2.0, 3.0], bias_tau_s: 120}
