# Issue 12: the thesis world flown by the fast 0.8 kg racer (config/vehicles/racer_fast.yaml).
extends: thesis
name: racer_fast_thesis
description: thesis world, fast 0.8 kg racer
vehicle: racer_fast
