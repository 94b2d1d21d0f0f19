# The thesis simulation's target: one square tag with 20 cm sides (4.3.1).
name: single020
family: tag36h11
deck_m: [-0.2, 0.2, -0.2, 0.2]
deck_albedo: 0.9
texel_m: 0.0005
tags:
  - {id: 0, size_m: 0.20, x_m: 0.0, y_m: 0.0, yaw_deg: 0}
