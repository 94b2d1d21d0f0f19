# uEye UI-1221LE-like global-shutter camera (4.2): 752x480 grey, wide lens (~82 deg horizontal
# before distortion), OpenCV radial-tangential distortion (4.6)-(4.7).
name: ueye752
model: pinhole
width_px: 752
height_px: 480
fx_px: 430.0
fy_px: 430.0
cx_px: 375.5
cy_px: 239.5
dist: [-0.25, 0.07, 0.0005, -0.0003, -0.008]   # k1, k2, p1, p2, k3
rate_hz: 20.0
R_q_c: [0, -1, 0,  -1, 0, 0,  0, 0, -1]
t_q_c_m: [0.06, 0.0, -0.09]
sensor:
  exposure_s: 0.002      # indoor exposure of 4.2.1
  noise_std_dn: 2.0
  delay_s: 0.04
  delay_jitter_s: 0.005
