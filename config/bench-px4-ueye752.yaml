# Companion preset for scripts/bench_latency.py --mode demo (scenario bench_ueye752: 752x480 ueye752 camera).
# sitl's offboard link sends to 127.0.0.1:14540 (as PX4 SITL does); we listen there.
# GCS commands (scripts/gcs, MAVProxy, QGC on udp 14550) reach us through sitl's router.
links:
  autopilot: udpin://0.0.0.0:14540
autopilot: px4
control_hz: 50
camera:
  source: sitl://127.0.0.1:5600
  calibration: ueye752
  pad: default
target:
  system_id: 2
  source: GLOBAL_POSITION_INT
lander: lander
record_dir: null
