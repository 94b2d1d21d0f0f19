# Issue 12: the strong-wind world (campaign_strong_wind.yaml, 10 m/s + W20 10 m/s gusts) flown by the light quad.
extends: campaign_strong_wind
name: light500_strong_wind
description: wind 10 m/s + Dryden gusts, target 1 m/s, light 0.5 kg quad
vehicle: light500
