# The thesis simulation's camera (4.3.1): 65 deg field of view, square aspect ratio, ideal pinhole.
# fx = fy = (480 / 2) / tan(32.5 deg) = 376.7 px, centre (239.5, 239.5).
name: thesis65
model: pinhole
width_px: 480
height_px: 480
hfov_deg: 65.0
dist: []
rate_hz: 20.0
# extrinsic T_C^Q (4.12): camera x right -> body -y, y down -> body -x, optical axis -> body -z
R_q_c: [0, -1, 0,  -1, 0, 0,  0, 0, -1]
t_q_c_m: [0.06, 0.0, -0.09]
sensor:
  exposure_s: 0.002
  noise_std_dn: 2.0
  delay_s: 0.05
  delay_jitter_s: 0.005
