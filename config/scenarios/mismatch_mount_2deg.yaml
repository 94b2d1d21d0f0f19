# Issue 12 mismatch: the camera mounted 2.2 deg off its configured rotation (1.5 roll, 1.5 pitch, 0.5 yaw).
extends: thesis
name: mismatch_mount_2deg
description: thesis world, camera mount 2.2 deg off its configured rotation
camera_mount_error_deg: [1.5, 1.5, 0.5]
