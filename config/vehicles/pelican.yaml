# AscTec Pelican-like quadrotor, the thesis testbed (4.1).
# Thrust map (4.1): u_z = 23.133 c^2 + 21.646 c - 0.492 N for command c in 0..1
# -> 44.3 N at full command; hover at ~0.49 for 1.6 kg.
name: pelican
mass_kg: 1.6
inertia_kgm2: [0.0347, 0.0347, 0.0977]
arm_m: 0.21
torque_ratio_m: 0.016
thrust_map_n: [23.133, 21.646, -0.492]
motor_tau_s: 0.05
drag_trans: [0.10, 0.10, 0.15]
drag_rot: [0.003, 0.003, 0.003]
gear_height_m: 0.12
attitude:
  att_p_rp: 6.5
  att_p_yaw: 2.8
  rate_p_rp: 18.0
  rate_i_rp: 10.0
  rate_d_rp: 0.3
  rate_p_yaw: 8.0
  rate_i_yaw: 0.5
  max_rate_rp_dps: 220.0
  max_rate_yaw_dps: 200.0
