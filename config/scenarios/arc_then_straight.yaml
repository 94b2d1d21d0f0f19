# The thesis's indoor moving-target test (4.3.3): a UGV drives an arc then straight on; no wind indoors.
name: arc_then_straight
description: indoor UGV - arc for 10 s then straight at 0.5 m/s; vehicle airborne at 3 m nearby; calm
duration_s: 90
start: {mode: airborne, p_e_m: [0, 0, 3], yaw_deg: 90}
wind: {base_e_mps: [0, 0, 0], w20_mps: 0}
target:
  motion: arc_then_straight
  p0_e_m: [1, 1, 0]
  heading_deg: 90
  speed_mps: 0.5
  turn_rate_dps: -9.0
  arc_duration_s: 10
  deck_height_m: 0.35
  deck_size_m: 0.8
disturbance: {force_sigma_n: 0.05, torque_sigma_nm: 0.002}
