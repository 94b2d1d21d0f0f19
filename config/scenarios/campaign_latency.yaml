# Campaign (issue 6): camera latency 150 +- 50 ms (capture to delivery; Gaussian jitter sigma 50 ms)
# on a target at 2 m/s - tests delayed fusion at capture time (DESIGN.md).
name: campaign_latency
description: camera delay 150 ms +- 50 ms, target straight at 2 m/s, light wind + gusts
duration_s: 150
camera_delay_s: 0.15
camera_delay_jitter_s: 0.05
start: {mode: airborne, p_e_m: [-12, -10, 8], yaw_deg: 0}
wind: {base_e_mps: [2.0, -1.0, 0.0], w20_mps: 3.0, altitude_m: 8}
target: {motion: straight, p0_e_m: [0, 0, 0], heading_deg: 0, speed_mps: 2.0, deck_height_m: 0.3, deck_size_m: 1.0}
disturbance: {force_sigma_n: 0.1, torque_sigma_nm: 0.003}
