# A ship steaming at 3 m/s with 1 m heave, 5 deg roll and 2 deg pitch; fresh wind with gusts.
name: ship
description: ship at 3 m/s, deck 2 m above the water, 1 m heave, 5 deg roll, 2 deg pitch; wind + gusts
duration_s: 240
start: {mode: airborne, p_e_m: [-30, -10, 15], yaw_deg: 0}
wind: {base_e_mps: [-4.0, 2.0, 0.0], w20_mps: 6.0, altitude_m: 15}
target:
  motion: ship
  p0_e_m: [0, 0, 0]
  heading_deg: 0
  speed_mps: 3.0
  deck_height_m: 2.0
  deck_size_m: 6.0
  heave_amp_m: 1.0
  heave_period_s: 8.0
  roll_amp_deg: 5.0
  roll_period_s: 10.0
  pitch_amp_deg: 2.0
  pitch_period_s: 7.0
disturbance: {force_sigma_n: 0.2, torque_sigma_nm: 0.005}
