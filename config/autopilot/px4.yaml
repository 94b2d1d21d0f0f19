# PX4-like autopilot (sitl). Names in comments are the PX4 parameters each key stands for.
flavour: px4
control_rate_hz: 100.0
offboard:
  min_rate_hz: 2.0          # offboard setpoints must stream faster than this to count
  loss_timeout_s: 1.0       # COM_OF_LOSS_T
  failsafe: hold            # COM_OBL_RC_ACT: hold | land
  quat_norm_tol: 0.01
hold:                       # mc_pos_control
  pos_kp: 0.95              # MPC_XY_P
  vel_kp: 1.8               # MPC_XY_VEL_P_ACC
  vel_ki: 0.4               # MPC_XY_VEL_I_ACC
  z_kp: 1.0                 # MPC_Z_P
  z_vel_kp: 4.0             # MPC_Z_VEL_P_ACC
  z_vel_ki: 2.0             # MPC_Z_VEL_I_ACC
  max_speed_xy_mps: 5.0     # MPC_XY_VEL_MAX
  max_climb_mps: 3.0        # MPC_Z_VEL_MAX_UP
  max_descent_mps: 1.5      # MPC_Z_VEL_MAX_DN
  max_tilt_deg: 35.0        # MPC_TILTMAX_AIR
land:
  speed_mps: 0.7            # MPC_LAND_SPEED
  detect_time_s: 1.0
  detect_vz_mps: 0.5        # LNDMC_Z_VEL_MAX: |vz| below this (0.5 m/s leaves room for a heaving deck)
  disarm_after_land_s: 2.0  # COM_DISARM_LAND
  disarm_preflight_s: 10.0  # COM_DISARM_PRFLT
takeoff:
  default_alt_m: 2.5        # MIS_TAKEOFF_ALT
  climb_mps: 1.5            # MPC_TKO_SPEED
streams:                    # Hz; MAV_CMD_SET_MESSAGE_INTERVAL changes them at run time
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
  TIMESYNC: 1.0
