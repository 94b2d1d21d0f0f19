# The landing core for a pad with one 20 cm tag (config/pads/single020.yaml) under the thesis's 65 deg camera:
# lander_tuned, with the rendezvous / acquisition flown low enough that the one tag is detectable
# (docs/vision.md, "How high and how low each pad is seen": rule cruise height <= that pad's highest
# detection height with this camera, less a margin for tilt and the deck).
extends: lander_tuned
height:
  cruise_height_m: 3.0
