# Default landing pad: one multi-size pad so that some tag is detectable at 752x480 from 20 m
# down to touchdown.  Pad frame M: origin = landing point (the small tag's centre), x forward,
# y left, z up.  size_m = outer edge of the black border.  At yaw 0 a tag's printed top edge
# points along +x_M.
#  - id 0, 0.90 m: found from ~20 m (about 19 px at 20 m with ueye752) down to ~2 m
#  - id 2, 0.30 m: mid range, ~1-8 m
#  - id 1, 0.10 m: at the landing point, stays in view at touchdown (camera is 6 cm ahead of the CG)
name: default
family: tag36h11
deck_m: [-0.6, 0.6, -1.25, 0.55]     # x_min, x_max, y_min, y_max
deck_albedo: 0.9
texel_m: 0.001
tags:
  - {id: 0, size_m: 0.90, x_m: 0.0, y_m: -0.65, yaw_deg: 0}
  - {id: 1, size_m: 0.10, x_m: 0.0, y_m: 0.0, yaw_deg: 0}
  - {id: 2, size_m: 0.30, x_m: 0.0, y_m: 0.30, yaw_deg: 0}
