# Target driving a straight line at 2 m/s; light wind with gusts.
name: straight
description: airborne at 10 m, target on a straight line at 2 m/s, light wind + gusts
duration_s: 180
start: {mode: airborne, p_e_m: [-20, -15, 10], yaw_deg: 0}
wind: {base_e_mps: [2.0, -1.0, 0.0], w20_mps: 3.0, altitude_m: 10}
target: {motion: straight, p0_e_m: [0, 0, 0], heading_deg: 0, speed_mps: 2.0, deck_height_m: 0.3, deck_size_m: 1.0}
disturbance: {force_sigma_n: 0.1, torque_sigma_nm: 0.003}
