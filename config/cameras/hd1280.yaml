# A 1280x800 global-shutter module (OV9281 class), ~82 deg horizontal, mild barrel distortion.
name: hd1280
model: pinhole
width_px: 1280
height_px: 800
fx_px: 730.0
fy_px: 730.0
cx_px: 639.5
cy_px: 399.5
dist: [-0.12, 0.03, 0.0, 0.0, 0.0]
rate_hz: 30.0
R_q_c: [0, -1, 0,  -1, 0, 0,  0, 0, -1]
t_q_c_m: [0.06, 0.0, -0.09]
sensor:
  exposure_s: 0.002
  noise_std_dn: 2.0
  delay_s: 0.03
  delay_jitter_s: 0.004
