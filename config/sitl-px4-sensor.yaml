# Sensor mode (issue 15): precland sends LANDING_TARGET for the autopilot's own precision landing;
# it never sends setpoints or mode changes. Otherwise the sitl-px4 preset.
# Companion daemon preset for `python -m sitl --flavour px4 --scenario NAME`:
# sitl's offboard link sends to 127.0.0.1:14540 (as PX4 SITL does); we listen there.
# GCS commands (scripts/gcs, MAVProxy, QGC on udp 14550) reach us through sitl's router.
links:
  autopilot: udpin://0.0.0.0:14540
autopilot: px4
control_hz: 50
camera:
  source: sitl://127.0.0.1:5600
  calibration: thesis65
  pad: default
target:
  system_id: 2
  source: GLOBAL_POSITION_INT
lander: lander_tuned   # config/lander_tuned.yaml: Table 4.1 with the 50 Hz tracking gains, 40 deg tilt
                       # (the Pelican's thrust allows it; set vehicle.max_tilt_deg for your airframe) and the
                       # strong-wind view offset
record_dir: null
mode: sensor
