# The landing core for the fast 0.8 kg racer (config/vehicles/racer_fast.yaml), as its user would
# write it: lander_tuned's gains unchanged (no per-airframe tuning), only what the user knows of
# the airframe -- its mass, a rough drag figure, the hover thrust the autopilot reports.
extends: lander_tuned
tracking:
  touchdown_height_m: 0.05   # = the airframe's CG above its feet (docs/landing-core.md)
vehicle:
  mass_kg: 0.8
  drag_coeff_q: [0.01, 0.01, 0.03]   # ~2.3 N at 15 m/s
  hover_thrust_init: 0.40
