# The thesis's actual lens: ~180 deg fisheye on the 752x480 uEye (4.2), OpenCV fisheye
# (Kannala-Brandt, equidistant-like) model: r = f * theta_d, theta_d = theta (1 + k1 theta^2 + ...).
name: fisheye752
model: fisheye
width_px: 752
height_px: 480
fx_px: 240.0
fy_px: 240.0
cx_px: 375.5
cy_px: 239.5
dist: [-0.01, 0.004, -0.001, 0.0]   # k1..k4
rate_hz: 20.0
R_q_c: [0, -1, 0,  -1, 0, 0,  0, 0, -1]
t_q_c_m: [0.06, 0.0, -0.09]
sensor:
  exposure_s: 0.002
  noise_std_dn: 2.0
  delay_s: 0.04
  delay_jitter_s: 0.005
  max_fov_deg: 185.0
