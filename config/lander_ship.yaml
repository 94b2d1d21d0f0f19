# lander_tuned for a pad on a heaving deck (a ship): the height filter also estimates the pad's
# vertical velocity (estimation/height.py, docs/estimation.md "A pad that moves vertically").
#
# Not the default, because on a deck that does not heave it blinds the deck-edge check of the
# blind final descent: a sonar reading that drops past a raised deck's edge (0.3 m: a car roof) is
# explained as the pad moving down, the height estimate follows it, and the go-around never comes
# (zigzag_hard seed 2, rendered: the filter took a 0.28 m drop as w = -0.6 m/s and the vehicle
# landed on the ground 1.1 m off the pad).  On a ship the pad does heave, and the four-state
# filter's height was 0.5-1 m high at contact.  Choose this file when the pad heaves.
extends: lander_tuned
height_filter:
  # ~ a deck accelerating 0.5 m/s^2 RMS, correlated over ~1 s (1 m of heave at 8 s peaks at 0.62 m/s^2)
  q_deck_accel: 0.2
