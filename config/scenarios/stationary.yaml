# Indoor-style landing on a stationary pad (thesis 4.3.3, first test): airborne at 4 m, pad nearby, calm.
name: stationary
description: airborne at 4 m, stationary pad 3 m away, calm air
duration_s: 120
start: {mode: airborne, p_e_m: [0, 0, 4], yaw_deg: 90}
wind: {base_e_mps: [0, 0, 0], w20_mps: 0}
target: {motion: stationary, p0_e_m: [2, 2, 0], deck_height_m: 0.3, deck_size_m: 1.0}
disturbance: {force_sigma_n: 0.05, torque_sigma_nm: 0.002}
