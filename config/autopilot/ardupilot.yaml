# ArduPilot Copter-like autopilot (sitl). Names in comments are the ArduPilot parameters.
flavour: ardupilot
control_rate_hz: 100.0
offboard:                   # only min_rate_hz / quat_norm_tol matter for this flavour
  min_rate_hz: 2.0
  loss_timeout_s: 1.0
  failsafe: hold
  quat_norm_tol: 0.01
guided:
  options: 0                # GUID_OPTIONS; bit 3 (8): SET_ATTITUDE_TARGET thrust is thrust, not climb rate
  timeout_s: 3.0            # GUID_TIMEOUT
  speed_up_mps: 2.5         # WPNAV_SPEED_UP  (thrust 1.0)
  speed_down_mps: 1.5       # WPNAV_SPEED_DN  (thrust 0.0)
hold:                       # AC_PosControl (LOITER)
  pos_kp: 1.0               # PSC_POSXY_P
  vel_kp: 2.0               # PSC_VELXY_P
  vel_ki: 1.0               # PSC_VELXY_I
  z_kp: 1.0                 # PSC_POSZ_P
  z_vel_kp: 5.0             # PSC_VELZ_P
  z_vel_ki: 2.0
  max_speed_xy_mps: 5.0     # LOIT_SPEED
  max_climb_mps: 2.5        # PILOT_SPEED_UP
  max_descent_mps: 1.5      # PILOT_SPEED_DN
  max_tilt_deg: 45.0        # ANGLE_MAX (Copter's default is 30): GUIDED attitude targets are clipped to it too
                            # (sitl/autopilot/lean.py); raised so the sitl-ardupilot preset's lander_tuned
                            # (40 deg) can fly; the companion refuses a lander steeper than ANGLE_MAX
land:
  speed_mps: 0.5            # LAND_SPEED
  detect_time_s: 1.0
  detect_vz_mps: 0.5        # LAND_DETECTOR vz: |vz| below this (0.5 m/s leaves room for a heaving deck)
  disarm_after_land_s: 0.5  # LAND mode disarms on touchdown
  disarm_preflight_s: 10.0  # DISARM_DELAY
takeoff:
  default_alt_m: 2.5
  climb_mps: 1.5            # PILOT_TKOFF / WPNAV_SPEED_UP
streams:
  HEARTBEAT: 1.0
  SYS_STATUS: 1.0
  EXTENDED_SYS_STATE: 2.0
  HIGHRES_IMU: 50.0
  ATTITUDE: 50.0
  ATTITUDE_QUATERNION: 50.0
  GLOBAL_POSITION_INT: 10.0
  GPS_RAW_INT: 5.0
  LOCAL_POSITION_NED: 30.0
  SCALED_PRESSURE: 10.0
  ALTITUDE: 10.0
  DISTANCE_SENSOR: 20.0
  HOME_POSITION: 0.5
  TIMESYNC: 0.0             # ArduPilot does not start TIMESYNC by itself
