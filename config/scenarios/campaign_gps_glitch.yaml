# Campaign (issue 6): a 20 m vehicle-GPS glitch (step for 10 s) during the inertial approach of the
# thesis simulation world (target on an arc, wind [3, -4, 0.2] + Dryden).
name: campaign_gps_glitch
description: thesis world + a 20 m vehicle GPS step at t = 20 s lasting 10 s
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
disturbance: {force_sigma_n: 0.2, torque_sigma_nm: 0.005}
gps_glitch: {t_s: 20.0, offset_e_m: [20.0, 0.0, 0.0], duration_s: 10.0}
