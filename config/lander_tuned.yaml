# Gains tuned for the 50 Hz loop; everything not listed keeps config/lander.yaml (thesis Table 4.1).
# The relative estimate carries little lag here (IMU acceleration as the model input, delayed
# fusion at capture time), so the tracking loop can be ~5x stiffer than the thesis's 20 Hz one;
# the wind estimate is filtered less so the drag feed-forward follows the gusts.  It also leans
# further (40 deg, for the simulated Pelican: check your airframe first; a real ArduPilot also caps
# GUIDED lean angles at ANGLE_MAX, 30 deg by default) and sits upwind in strong wind (view offset).
vehicle:
  # The Pelican has the thrust for 40 deg: level at the limit needs 22.7 N of its 41 N (thrust_max
  # 0.95 through (4.1)), leaving ~8 m/s^2 of climb authority.  30 deg allows 10.2 m/s of steady
  # airspeed, 40 deg 13.1 m/s (guidance/envelope.py): enough to hold over a target in a 10 m/s wind.
  max_tilt_deg: 40.0
  max_accel_mps2: 8.5          # >= g tan(40 deg) = 8.2, else this clip limits the tilt to 31 deg
tracking:
  k_r_p: 3.0
  k_r_i: 1.0
  k_r_d: 3.2
  descent_error_low_m: 0.08   # below low_height_m (1.5 m): descend only while within 8 cm
  descent_error_m: 0.5        # above low_height_m: a gusty wind moves the pad more than 0.3 m at 10 m
  descent_patience_s: 10.0    # a frozen descent relaxes its threshold (+100 % per 10 s frozen)
  view_offset_fraction: 0.8   # sit upwind so the leaning camera keeps the pad in view (guidance/view.py);
  view_offset_free_deg: 10.0  # only the lean beyond 10 deg: the thesis wind is (mostly) left alone
  # issue 11 (docs/estimation.md): ride with a manoeuvring target and go down only when the error
  # predicted at contact is small (lander_tuned_legacy.yaml flies the same gains without these)
  accel_feedforward: 1.0      # the target's estimated acceleration fed forward beside the drag (3.18)
  descent_gate: contact       # below low_height_m: predicted error at contact < contact_error_m, never relaxed
  contact_error_m: 0.10        # the touchdown p95 goal; predicted 0.5 s ahead (contact_horizon_s)
  # the last metre (docs/landing-core.md): go around rather than land off the deck, and motors off
  # only on contact evidence (a stall, the rangefinder at its minimum), never on the prediction alone
  go_around_error_m: 0.30      # in FINAL: climb back when the estimated error > 0.3 m (a 1 m deck: 0.2 m of margin)
  touchdown_confirm: contact
  impact_dv_mps: 0.25          # ... or the deck stopping >= 0.25 m/s of descent (the IMU), the sonar at its minimum
  descent_fix_max_age_s: 0.3   # descend (and go blind) only on a pad fix at most 0.3 s old: never chase the prediction down
  deck_edge_m: 0.15            # go around when the sonar sees the surface > 0.15 m below the pad: past a raised deck's edge
relative:
  target_model: singer        # the target's manoeuvre acceleration as a Singer state (sigma 1 m/s^2, tau 2 s)
  estimate_time_offset: true  # camera stamp -> capture offset estimated online (thesis 4.2.3 done in flight)
  time_offset_sigma_s: 0.05   # prior: the configured camera delay may be off by ~50 ms
wind:
  tau_s: 0.5
