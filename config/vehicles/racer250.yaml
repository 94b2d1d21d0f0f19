# A 250-class racing quad: light, agile, fast motors, ~4.4:1 thrust to weight.  SI units.
name: racer250
mass_kg: 0.55
inertia_kgm2: [0.0025, 0.0025, 0.0045]   # kg m^2
arm_m: 0.125
torque_ratio_m: 0.012                    # N m / N
thrust_map_n: [16.0, 8.0, 0.0]           # u_z = 16 c^2 + 8 c (N): 24 N at full command
motor_tau_s: 0.02
drag_trans: [0.03, 0.03, 0.05]           # N / (m/s)^2
drag_rot: [0.0003, 0.0003, 0.0003]       # N m / (rad/s)^2
drag_linear: [0.0, 0.0, 0.0]             # N / (m/s)
gear_height_m: 0.04
attitude:
  att_p_rp: 8.0
  att_p_yaw: 3.0
  rate_p_rp: 40.0
  rate_i_rp: 20.0
  rate_d_rp: 0.3
  rate_p_yaw: 12.0
  rate_i_yaw: 1.0
  max_rate_rp_dps: 600.0
  max_rate_yaw_dps: 400.0
