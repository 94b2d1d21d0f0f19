# Issue 12 mismatch: the autopilot's attitude loop twice as slow (time constant x2), thesis world.
extends: thesis
name: mismatch_att_slow
description: thesis world, autopilot attitude-loop time constant x2
vehicle_scale: {attitude_tau: 2.0}
