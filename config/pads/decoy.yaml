# A decoy pad for the fault matrix's second_pad case (scenario e2e_arc_decoy): the default pad's
# geometry printed with tag ids 10, 11, 12, which no shipped companion layout has.  sitl's camera
# draws it beside the real pad (scenario keys decoy_pad, decoy_offset_m); it must never be landed on.
name: decoy
family: tag36h11
deck_m: [-0.6, 0.6, -1.25, 0.55]
deck_albedo: 0.9
texel_m: 0.001
tags:
  - {id: 10, size_m: 0.90, x_m: 0.0, y_m: -0.65, yaw_deg: 0}
  - {id: 11, size_m: 0.10, x_m: 0.0, y_m: 0.0, yaw_deg: 0}
  - {id: 12, size_m: 0.30, x_m: 0.0, y_m: 0.30, yaw_deg: 0}
