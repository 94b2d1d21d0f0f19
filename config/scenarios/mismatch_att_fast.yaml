# Issue 12 mismatch: the autopilot's attitude loop twice as fast (time constant x0.5), thesis world.
extends: thesis
name: mismatch_att_fast
description: thesis world, autopilot attitude-loop time constant x0.5
vehicle_scale: {attitude_tau: 0.5}
