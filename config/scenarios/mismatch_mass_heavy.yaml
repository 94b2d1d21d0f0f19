# Issue 12 mismatch: the Pelican 25 % heavier than its config says (mass and inertia), thesis world.
extends: thesis
name: mismatch_mass_heavy
description: thesis world, true mass +25 % of the configured
vehicle_scale: {mass: 1.25}
