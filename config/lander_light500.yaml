# The landing core for the light 0.5 kg quad (config/vehicles/light500.yaml), as its user would
# write it: lander_tuned's gains unchanged (no per-airframe tuning), only what the user knows of
# the airframe -- its mass, a rough drag figure, the hover thrust the autopilot reports.
extends: lander_tuned
tracking:
  touchdown_height_m: 0.06   # = the airframe's CG above its feet (docs/landing-core.md)
vehicle:
  mass_kg: 0.5
  # mostly linear drag in truth; a user's single quadratic figure: ~1.6 N at 8 m/s -> 0.025
  drag_coeff_q: [0.025, 0.025, 0.04]
  hover_thrust_init: 0.44      # MPC_THR_HOVER / MOT_THST_HOVER as the autopilot learnt it
