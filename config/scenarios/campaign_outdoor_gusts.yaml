# Campaign (issue 6): the thesis's failed outdoor case (4.3.4) - wind 5-10 km/h with gusts,
# a slowly moving target, camera outdoors.  Mean wind ~7.6 km/h, Dryden gusts with W20 = 10 km/h.
name: campaign_outdoor_gusts
description: outdoor, wind 2.1 m/s (7.6 km/h) + Dryden gusts (W20 2.8 m/s), target straight at 1 m/s
duration_s: 150
start: {mode: airborne, p_e_m: [-10, -8, 6], yaw_deg: 45}
wind: {base_e_mps: [1.5, -1.5, 0.0], w20_mps: 2.8, altitude_m: 6}
target: {motion: straight, p0_e_m: [0, 0, 0], heading_deg: 30, speed_mps: 1.0, deck_height_m: 0.3, deck_size_m: 1.0}
disturbance: {force_sigma_n: 0.15, torque_sigma_nm: 0.004}
