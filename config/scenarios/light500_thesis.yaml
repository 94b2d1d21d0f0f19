# Issue 12: the thesis world (thesis.yaml) flown by the light 0.5 kg quad (config/vehicles/light500.yaml).
# Fly it with its user's lander config: light500_thesis@lander_light500.
extends: thesis
name: light500_thesis
description: thesis world, light 0.5 kg quad (fast attitude loop, mostly linear drag)
vehicle: light500
