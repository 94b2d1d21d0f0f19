# A light 0.5 kg quad (issue 12's second airframe): a faster attitude loop than the Pelican, and
# drag that is mostly linear in airspeed (rotor / induced drag), little parasitic.  SI units.
# Thrust map u_z = 12 c^2 + 6 c (N): 18 N at full command (T/W 3.7), hover at c ~0.44.
# Steady airspeed at 40 deg: 0.12 v + 0.01 v^2 = m g tan(40) -> ~15 m/s.
name: light500
mass_kg: 0.5
inertia_kgm2: [0.0024, 0.0024, 0.0042]   # kg m^2
arm_m: 0.11
torque_ratio_m: 0.013                    # N m / N
thrust_map_n: [12.0, 6.0, 0.0]
motor_tau_s: 0.03
drag_trans: [0.01, 0.01, 0.02]           # N / (m/s)^2
drag_rot: [0.0004, 0.0004, 0.0004]       # N m / (rad/s)^2
drag_linear: [0.12, 0.12, 0.15]          # N / (m/s): most of this airframe's drag
gear_height_m: 0.06
attitude:
  att_p_rp: 10.0
  att_p_yaw: 3.5
  rate_p_rp: 30.0
  rate_i_rp: 15.0
  rate_d_rp: 0.25
  rate_p_yaw: 10.0
  rate_i_yaw: 1.0
  max_rate_rp_dps: 400.0
  max_rate_yaw_dps: 300.0
