# Issue 12 mismatch: lander_tuned with a hover-thrust guess half the Pelican's (0.49 -> 0.245).
extends: lander_tuned
vehicle:
  hover_thrust_init: 0.245
