# Landing-core gains and thresholds (guidance/params.py documents every key).
# Controller gains: thesis Table 4.1; thresholds: thesis 3.2-3.4 and 4.3.1.
# relative / target_filter / height_filter: the estimators of estimation/ (relative.py, inertial.py, height.py).
vehicle:
  mass_kg: 1.6
  drag_coeff_q:
  - 0.1
  - 0.1
  - 0.15
  max_tilt_deg: 30.0
  max_accel_mps2: 6.0
  thrust_map_a: 23.133
  thrust_map_b: 21.646
  thrust_map_c: -0.492
  thrust_map: linear
  hover_thrust_init: 0.5
  hover_thrust_tau_s: 2.0
  thrust_min: 0.05
  thrust_max: 0.95
rendezvous:
  v_m_mps: 6.0
  recompute_period_s: 5.0
  recompute_min_shift_m: 5.0
  handover_radius_m: 15.0
  min_time_to_go_s: 2.0
  k_at_i: 0.04
  k_at_d: 0.3
  k_ct_p: 0.2
  k_ct_i: 0.04
  k_ct_d: 0.4
  integrator_limit_mps2: 3.0
  integrate_below_mps: 1.5
  adapt_speed: true            # fast target: fly target speed + margin, capped by the airframe (guidance/envelope.py)
  speed_margin_mps: 2.0
  max_airspeed_fraction: 0.9
acquisition:
  k_e_p: 0.2
  k_e_i: 0.15
  k_e_d: 0.85
  integrator_limit_mps2: 3.0
  integrate_below_m: 3.0
  search_pattern: expanding_square
  search_after_s: 4.0
  search_start_radius_m: 4.0
  search_speed_mps: 1.5
  search_spacing_m: 0.0
  search_max_radius_m: 15.0
  camera_fov_deg: 65.0
  rendezvous_again_m: 30.0
tracking:
  k_r_p: 0.6
  k_r_i: 0.3
  k_r_d: 0.85
  integrator_limit_mps2: 3.0
  integrate_below_m: 0.5
  descent_rate_mps: 0.4
  descent_error_m: 0.3
  low_height_m: 1.5
  descent_error_low_m: 0.3
  descent_patience_s: 0.0
  blind_height_m: 0.8
  final_descent_rate_mps: 0.4
  touchdown_height_m: 0.08
  final_timeout_s: 6.0
  loss_timeout_s: 1.5
  lost_low_height_m: 2.0
  reacquire_height_m: 5.0
  max_retries: 3
  tracking_height_m: 10.0
  view_offset_fraction: 0.0   # 0 = regulate P_r to zero as the thesis (guidance/view.py)
  view_offset_max_m: 6.0
  view_offset_free_deg: 6.0
height:
  k_z_p: 1.2
  k_z_i: 0.3
  k_z_d: 1.8
  integrator_limit_mps2: 2.0
  max_up_accel_mps2: 4.0
  max_down_accel_mps2: 4.0
  cruise_height_m: 0.0
  max_climb_rate_mps: 2.5
  max_descent_rate_mps: 2.5
  climb_rate_gain: 1.0
abort:
  safe_height_m: 10.0
  hold_s: 3.0
  k_p: 0.5
  k_d: 1.2
feasibility:                   # abort early when the target / wind is beyond the airframe (guidance/feasibility.py)
  enabled: true
  airspeed_fraction: 1.0
  tau_s: 2.0
  wind_tau_s: 15.0
  hold_s: 5.0
  up_margin_mps2: 4.0
start:
  stale_attitude_s: 0.5
  stale_nav_s: 1.5
  stale_target_s: 3.0
wind:
  enabled: true
  tau_s: 3.0
  max_wind_mps: 25.0
relative:
  q_accel_xy: 0.1
  q_accel_z: 0.2
  estimate_accel_bias: true
  q_bias: 0.02
  init_vel_sigma_mps: 1.0
  init_bias_sigma_mps2: 0.5
  history_s: 0.5
  max_lead_s: 0.25               # refuse camera stamps further ahead of the IMU (a bad clock)
  nis_gate: 16.27
  reinit_after_rejections: 5
  lost_timeout_s: 1.0
  min_meas_sigma_m: 0.005
target_filter:
  q_accel_xy: 0.3
  q_accel_z: 0.1
  sigma_pos_m: 1.0
  sigma_vel_mps: 0.3
  init_sigma_vel_mps: 3.0
  nis_gate: 27.86
  nis_gate_3dof: 21.11
  reinit_after_rejections: 10
  history_s: 1.0
height_filter:
  variant: relative
  q_accel: 0.2
  q_b_baro: 0.01
  q_b_sonar: 0.02
  sigma_baro_m: 0.4
  sigma_climb_mps: 0.15
  sigma_sonar_m: 0.03
  min_camera_sigma_m: 0.01
  init_sigma_z_m: 1.0
  init_sigma_dz_mps: 0.5
  init_sigma_b_baro_m: 3.0
  init_sigma_b_sonar_m: 0.5
  q_deck_accel: 0.0          # > 0: the pad's vertical velocity as a fifth state (a ship's heave; lander_ship 0.2)
  init_sigma_deck_mps: 0.5
  nis_gate_1dof: 10.83
  nis_gate_2dof: 13.82
  history_s: 0.5
  max_lead_s: 0.25
  capture_offsets: true
  sonar:
    jump_tol_m: 0.3
    max_rate_mps: 3.0
    confirm_count: 4
    ref_timeout_s: 1.0
    range_margin_m: 0.02
height_source: height_filter
