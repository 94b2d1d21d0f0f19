# Issue 12 mismatch: the Pelican 25 % lighter than its config says, thesis world.
extends: thesis
name: mismatch_mass_light
description: thesis world, true mass -25 % of the configured
vehicle_scale: {mass: 0.75}
