# End-to-end sensor mode (issue 15): airborne at 6 m almost above a stationary pad, calm air, so the
# autopilot's own precision landing (PX4 AUTO.PRECLAND, ArduPilot LAND + PLND) sees it at once.
name: e2e_precland_stationary
description: airborne at 6 m, stationary pad 0.6 m off, calm air (sensor-mode e2e)
duration_s: 120
start: {mode: airborne, p_e_m: [0, 0, 6], yaw_deg: 90}
wind: {base_e_mps: [0, 0, 0], w20_mps: 0}
target: {motion: stationary, p0_e_m: [0.5, 0.3, 0], deck_height_m: 0.3, deck_size_m: 1.0}
disturbance: {force_sigma_n: 0.05, torque_sigma_nm: 0.002}
