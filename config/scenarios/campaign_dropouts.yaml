# Campaign (issue 6): vision dropouts of 1, 2 and 3 s (no detections at all: glare, occlusion)
# while tracking a target at 1 m/s - tests prediction, loss timeout and re-acquisition.
name: campaign_dropouts
description: vision dropouts 1-3 s during tracking (t = 12, 22, 34, 48 s), target straight at 1 m/s
duration_s: 150
start: {mode: airborne, p_e_m: [-4, -3, 8], yaw_deg: 0}
wind: {base_e_mps: [1.0, -1.0, 0.0], w20_mps: 2.0, altitude_m: 8}
target: {motion: straight, p0_e_m: [0, 0, 0], heading_deg: 0, speed_mps: 1.0, deck_height_m: 0.3, deck_size_m: 1.0}
disturbance: {force_sigma_n: 0.1, torque_sigma_nm: 0.003}
vision_dropouts: [[12, 1.0], [22, 2.0], [34, 3.0], [48, 1.5]]
