# e2e_arc with a decoy pad (config/pads/decoy.yaml: ids 10-12, not in the companion's layout) printed
# 2.5 m to the left of the real pad (+y of its frame), on the same deck plane and moving with it.
# scripts/faults.py second_pad: the landing must end on the real pad, never on the decoy.
extends: e2e_arc
name: e2e_arc_decoy
description: e2e_arc with a decoy pad (tag ids 10-12) 2.5 m beside the real one
decoy_pad: decoy
decoy_offset_m: [0.0, 2.5]
