# lander_tuned.yaml as it was before issue 11, with the switches that restore that estimator and descent
# logic exactly: a constant-velocity target with a random-walk relative-acceleration bias, stamps taken
# as true capture times, no acceleration feed-forward, the 'error' descent gate relaxed by
# descent_patience_s.  For before/after campaign rows (harness/campaign.py); tests check that it
# differs from lander_tuned.yaml only in those switches.
#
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
  accel_feedforward: 0.0      # issue 11 switches, as before it:
  descent_gate: error
  go_around_error_m: 0.0      # the last metre as before: blind final always continues,
  touchdown_confirm: predicted # motors off at the predicted touchdown height
  descent_fix_max_age_s: 0.0  # and the descent ramps on the prediction until the pad counts as lost
  deck_edge_m: 0.0            # and the rangefinder's view past the deck's edge is not used
  impact_dv_mps: 0.0          # nor the deck's impact in the accelerometer
wind:
  tau_s: 0.5
relative:
  target_model: cv
  estimate_time_offset: false
