# Issue 12: the thesis world with the thesis's own pad, one 20 cm tag (config/pads/single020.yaml).
extends: thesis
name: thesis_single020
description: thesis world, single 20 cm tag pad
pad: single020
