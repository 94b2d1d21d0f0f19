# Issue 12: the strong-wind world flown by the fast racer.
extends: campaign_strong_wind
name: racer_fast_strong_wind
description: wind 10 m/s + Dryden gusts, target 1 m/s, fast 0.8 kg racer
vehicle: racer_fast
