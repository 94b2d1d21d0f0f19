# Issue 12 mismatch: the Pelican's true drag twice the configured, thesis world.
extends: thesis
name: mismatch_drag_double
description: thesis world, true drag x2 of the configured
vehicle_scale: {drag: 2.0}
