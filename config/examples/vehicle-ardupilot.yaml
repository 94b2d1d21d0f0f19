# Example vehicle config: an ArduPilot (ArduCopter) autopilot on a serial port, a V4L2 camera, MAVLink
# signing, flight records. Install it as /etc/precland/vehicle.yaml with camera-ros.yaml (your
# calibration) and signing.key beside it: relative paths here are relative to this file's directory.
#
#   python -m companion.signing --create /etc/precland/signing.key     # mode 0600, 32 random bytes
#   precland --config /etc/precland/vehicle.yaml --check                # validates all of it, writes nothing
#   sudo scripts/install-systemd --config /etc/precland/vehicle.yaml
#
# --check does not need the camera (/dev/video0) or the serial port to be there: it says so in a
# "note:" line; the daemon opens the camera when it appears.
#
# ArduPilot side (TELEM2 to the companion): SERIAL2_PROTOCOL = 2 (MAVLink 2), SERIAL2_BAUD = 921;
# the companion sets GUID_OPTIONS bit 3 and lowers GUID_TIMEOUT to 1 s itself (ardupilot.*) and reads ANGLE_MAX: a lander
# vehicle.max_tilt_deg above ANGLE_MAX is refused at the land command.
links:
  autopilot: serial:///dev/ttyAMA0:921600     # Raspberry Pi UART; a USB adapter is serial:///dev/ttyUSB0:921600
autopilot: ardupilot
camera:
  source: /dev/video0                         # V4L2 device (OpenCV VideoCapture); a GStreamer pipeline also works
  calibration: camera-ros.yaml                # next to this file; OpenCV or ROS camera_info YAML
  R_q_c_rows: [0, -1, 0, -1, 0, 0, 0, 0, -1]  # camera -> body rotation R_C^Q, row by row (the thesis mount, looking down)
  p_q_c_m: [0.06, 0.0, -0.09]                 # camera position in the body frame Q, m (thesis (4.12)); measure yours
  pad: default                                # config/pads/default.yaml, or a path
  fixed_delay_s: 0.0                          # capture -> frame read delay (4.13): measure yours and set it
target:
  system_id: 2                                # the pad vehicle broadcasting GLOBAL_POSITION_INT
  source: GLOBAL_POSITION_INT
ardupilot:
  use_thrust: true                            # GUID_OPTIONS bit 3: SET_ATTITUDE_TARGET thrust is thrust
  max_guid_timeout_s: 1.0                     # GUID_TIMEOUT lowered to 1 s: a dead companion's last thrust is not flown 3 s
signing_key: signing.key                      # next to this file, mode 0600
lander: lander_tuned                          # config/lander_tuned.yaml; set vehicle.* for your airframe
record_dir: auto                              # /var/lib/precland/records under the systemd unit
                                              # (StateDirectory=), else ~/.local/state/precland/records
record_max_mb: 2000                           # oldest records deleted beyond 2 GB ...
record_max_count: 200                         # ... or 200 records
