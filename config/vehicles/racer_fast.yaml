# A fast 0.8 kg racer (issue 12's third airframe), built to follow a car at 15-20 m/s: low parasitic
# drag, T/W 4.5.  SI units.  Thrust map u_z = 25 c^2 + 10 c (N): 35 N at full command, hover at c ~0.40.
# Steady airspeed at 40 deg: 0.03 v + 0.008 v^2 = m g tan(40) -> ~27 m/s.
name: racer_fast
mass_kg: 0.8
inertia_kgm2: [0.0035, 0.0035, 0.0065]   # kg m^2
arm_m: 0.12
torque_ratio_m: 0.012                    # N m / N
thrust_map_n: [25.0, 10.0, 0.0]
motor_tau_s: 0.025
drag_trans: [0.008, 0.008, 0.02]         # N / (m/s)^2
drag_rot: [0.0004, 0.0004, 0.0004]       # N m / (rad/s)^2
drag_linear: [0.03, 0.03, 0.05]          # N / (m/s)
gear_height_m: 0.05
attitude:
  att_p_rp: 9.0
  att_p_yaw: 3.0
  rate_p_rp: 35.0
  rate_i_rp: 18.0
  rate_d_rp: 0.3
  rate_p_yaw: 12.0
  rate_i_yaw: 1.0
  max_rate_rp_dps: 500.0
  max_rate_yaw_dps: 300.0
