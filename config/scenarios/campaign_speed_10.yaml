# Campaign (issue 6): target speed sweep - straight-line target at 10 m/s crossing ahead of the
# vehicle, light wind + gusts, otherwise the thesis's sensors.
name: campaign_speed_10
description: target straight at 10 m/s crossing 40 m ahead, vehicle at 10 m, light wind + gusts
duration_s: 150
start: {mode: airborne, p_e_m: [0, 0, 10], yaw_deg: 90}
wind: {base_e_mps: [1.0, -1.0, 0.0], w20_mps: 2.0, altitude_m: 10}
target: {motion: straight, p0_e_m: [-20, 40, 0], heading_deg: 0, speed_mps: 10.0, deck_height_m: 0.3, deck_size_m: 1.0}
disturbance: {force_sigma_n: 0.1, torque_sigma_nm: 0.003}
