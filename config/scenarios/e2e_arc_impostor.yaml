# e2e_arc with an impostor pad (config/pads/impostor.yaml: the real pad's tag ids 0-2 printed at
# impossible sizes, ids 0 and 2 swapped) 2.5 m to the left of the real pad (+y of its frame), on the
# same deck plane and moving with it.  scripts/faults.py impostor_tags: every id is seen twice while
# both are in view; the companion must keep the sightings the rest of its layout agrees with, reject
# (and count) the others, and land on the real pad.
extends: e2e_arc
name: e2e_arc_impostor
description: e2e_arc with an impostor pad (the layout's ids at impossible sizes) 2.5 m beside the real one
decoy_pad: impostor
decoy_same_ids: true
decoy_offset_m: [0.0, 2.5]
