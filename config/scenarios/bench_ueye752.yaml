# scripts/bench_latency.py --mode demo: the e2e_arc world seen by a 752x480 camera at 30 Hz
# (config/cameras/ueye752), with NO simulated capture-to-delivery delay, so the measured
# capture -> setpoint latency is the companion's own (plus the loopback frame transport).
name: bench_ueye752
description: latency / CPU bench - e2e_arc world, 752x480 camera at 30 Hz, zero simulated camera delay
duration_s: 120
camera: ueye752
camera_rate_hz: 30
camera_delay_s: 0.0
camera_delay_jitter_s: 0.0
start: {mode: airborne, p_e_m: [0, 0, 6], yaw_deg: 90}
wind: {base_e_mps: [1.5, -2.0, 0.1], w20_mps: 3.0, altitude_m: 6}
target:
  motion: arc
  p0_e_m: [0.6, 0.3, 0]
  heading_deg: 90
  speed_mps: 0.5
  turn_rate_dps: 2.0
  deck_height_m: 0.3
  deck_size_m: 2.5
  gps: {rate_hz: 10}
disturbance: {force_sigma_n: 0.1, torque_sigma_nm: 0.002}
