# Issue 12 mismatch: the Pelican's true drag half the configured, thesis world.
extends: thesis
name: mismatch_drag_half
description: thesis world, true drag x0.5 of the configured
vehicle_scale: {drag: 0.5}
