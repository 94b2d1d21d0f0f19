# First-run scenario: the vehicle rests on the ground at the origin, disarmed; calm air.
# The pad sits on a stationary target 5 m east.
name: hover
description: on the ground at the origin, disarmed, calm; stationary pad 5 m east
duration_s: 600
start: {mode: ground, p_e_m: [0, 0, 0], yaw_deg: 90}
wind: {base_e_mps: [0, 0, 0], w20_mps: 0}
target: {motion: stationary, p0_e_m: [5, 0, 0], deck_height_m: 0.3, deck_size_m: 1.0}
