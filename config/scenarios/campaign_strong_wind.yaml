# Campaign (issue 6): strong wind, 10 m/s mean plus Dryden gusts (W20 10 m/s), slow target.
name: campaign_strong_wind
description: wind 10 m/s from the west + Dryden gusts (W20 10 m/s), target straight at 1 m/s
duration_s: 150
start: {mode: airborne, p_e_m: [-15, -10, 10], yaw_deg: 0}
wind: {base_e_mps: [10.0, 0.0, 0.0], w20_mps: 10.0, altitude_m: 10}
target: {motion: straight, p0_e_m: [0, 0, 0], heading_deg: 90, speed_mps: 1.0, deck_height_m: 0.3, deck_size_m: 1.0}
disturbance: {force_sigma_n: 0.2, torque_sigma_nm: 0.005}
