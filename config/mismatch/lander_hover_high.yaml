# Issue 12 mismatch: lander_tuned with a hover-thrust guess twice the Pelican's (0.49 -> 0.95, the
# thrust_max clip): what a user copying another airframe's MPC_THR_HOVER would fly.
extends: lander_tuned
vehicle:
  hover_thrust_init: 0.95
