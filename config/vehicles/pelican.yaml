# AscTec Pelican-like quadrotor, the thesis testbed (4.1).  SI units; each key says its unit.
# Thrust map (4.1): u_z = 23.133 c^2 + 21.646 c - 0.492 N for command c in 0..1
# -> 44.3 N at full command; hover at ~0.49 for 1.6 kg.
name: pelican
mass_kg: 1.6
inertia_kgm2: [0.0347, 0.0347, 0.0977]   # J_x, J_y, J_z (kg m^2)
arm_m: 0.21                              # d in (2.11)
torque_ratio_m: 0.016                    # tau in (2.11): rotor yaw torque / thrust (N m / N)
thrust_map_n: [23.133, 21.646, -0.492]   # (4.1) coefficients a2, a1, a0 (N)
motor_tau_s: 0.05                        # first-order motor time constant
drag_trans: [0.10, 0.10, 0.15]           # mu^t of (2.13), body axes, N / (m/s)^2
drag_rot: [0.003, 0.003, 0.003]          # mu^r of (2.14), N m / (rad/s)^2
drag_linear: [0.0, 0.0, 0.0]             # rotor drag, N / (m/s); omitted by the thesis
gear_height_m: 0.12                      # CG above the feet
attitude:                                # PX4-like attitude / rate controller
  att_p_rp: 6.5                          # 1/s (MC_ROLL_P, MC_PITCH_P)
  att_p_yaw: 2.8                         # 1/s (MC_YAW_P)
  rate_p_rp: 18.0                        # 1/s: angular acceleration per rate error
  rate_i_rp: 10.0                        # 1/s^2
  rate_d_rp: 0.3                         # s * 1/s
  rate_p_yaw: 8.0
  rate_i_yaw: 0.5
  max_rate_rp_dps: 220.0
  max_rate_yaw_dps: 200.0
