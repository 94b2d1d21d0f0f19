# Issue 12: the thesis world with one 30 cm tag (config/pads/single030.yaml).
extends: thesis
name: thesis_single030
description: thesis world, single 30 cm tag pad
pad: single030
