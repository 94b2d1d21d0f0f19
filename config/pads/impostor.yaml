# An impostor pad for the fault matrix's impostor_tags case (scenario e2e_arc_impostor): the default
# pad's tag ids printed at impossible sizes -- ids 0 and 2 swapped (id 0 is 0.30 m here, 0.90 m in
# the layout; id 2 0.90 m instead of 0.30 m), id 1 in its place.  Seen alone its ranges are 3x
# wrong and its tags disagree with each other; seen beside the real pad every id appears twice.
# sitl's camera draws it beside the real pad (decoy_pad + decoy_same_ids); it must never be landed on.
name: impostor
family: tag36h11
deck_m: [-0.6, 0.6, -1.25, 0.55]
deck_albedo: 0.9
texel_m: 0.001
tags:
  - {id: 2, size_m: 0.90, x_m: 0.0, y_m: -0.65, yaw_deg: 0}
  - {id: 1, size_m: 0.10, x_m: 0.0, y_m: 0.0, yaw_deg: 0}
  - {id: 0, size_m: 0.30, x_m: 0.0, y_m: 0.30, yaw_deg: 0}
