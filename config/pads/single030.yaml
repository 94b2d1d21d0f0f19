# A single 0.30 m tag36h11 (measured: found in only ~20 % of 752x480 frames at 10 m).
name: single030
family: tag36h11
deck_m: [-0.25, 0.25, -0.25, 0.25]
deck_albedo: 0.9
texel_m: 0.0005
tags:
  - {id: 0, size_m: 0.30, x_m: 0.0, y_m: 0.0, yaw_deg: 0}
