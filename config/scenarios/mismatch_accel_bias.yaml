# Issue 12 mismatch: an accelerometer bias of 0.2 m/s^2 on every axis left by calibration, thesis world.
extends: thesis
name: mismatch_accel_bias
description: thesis world, accelerometer bias 0.2 m/s^2 per axis
sensors:
  imu: {accel_bias_mps2: [0.2, 0.2, 0.2]}
