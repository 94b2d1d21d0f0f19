# Issue 12 mismatch: the autopilot's tilt estimate 1.8 deg off (IMU board mounted 1 deg in roll, 1.5 deg
# in pitch from the thrust axes: the autopilot reports and flies the IMU's attitude), thesis world.
extends: thesis
name: mismatch_tilt_2deg
description: thesis world, autopilot tilt estimate 1.8 deg off (IMU mount)
sensors:
  imu: {mount_error_deg: [1.0, 1.5, 0.0]}
