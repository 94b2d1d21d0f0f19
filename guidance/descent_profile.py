"""Descent rate below ``low_height_m``: a fast band, then an exponential flare to a touchdown rate.

Thesis 3.4 descends on one ramp rate (``descent_rate_mps``, then ``final_descent_rate_mps`` once
blind), 0.4 m/s: the last 1.5 m take ~3.5 s, ~1.8 s of them blind.  That is the span in which a
braking, weaving or turning target takes the pad out of a low camera's view (issue 11's hard
manoeuvres), and the drift integrated while blind grows with its length (issue 12).  A faster
constant rate shortens it but meets the deck at that rate (0.7 m/s: touchdown vz up to 0.88 m/s,
issue 12's goal is p95 <= 0.6 m/s), and a rate *step* near the deck is not followed: the height
loop (3.26, K_z,p 1.2 / K_z,d 1.8) has a ~1 s time constant, so the vehicle still carries most of
the fast rate at contact.

The profile, with h the estimated CG height above the deck and h_td = ``touchdown_height_m``
(the CG height at contact: the gear height, docs/landing-core.md):

    v(h) = clip(v_td + k (h - h_0), v_td, v_band),  h_0 = max(h_td, the rangefinder's minimum)

``v_band`` = ``low_descent_rate_mps``, ``v_td`` = ``touchdown_rate_mps``, k = ``flare_gain_per_s``.
Inside the flare (v_td < v(h) < v_band), along a descent that follows it (dh/dt = -v):

    d/dt (-v) = -k dh/dt = k v                                               (upward, m/s^2)

which the height loop gets as an acceleration feed-forward beside (3.26), with the measured
descent speed for v (at most v(h)), so the vehicle follows the flare instead of lagging it.  In
the profile's span the height command follows the vehicle (velocity mode): a ramp integrated
ahead of a lagging vehicle added a P push of K_z,p * 0.2-0.3 m that carried the band's rate into
the deck (point-mass world: 0.46 m/s at contact with the flare, 0.86 without).  The flare starts (v_band - v_td) / k above h_td and lasts
ln(v_band / v_td) / k.  Outside the flare the feed-forward is 0 (constant rate).

Not in the thesis: it is off (``low_descent_rate_mps`` 0) in every shipped config until campaign
rows show it; docs/landing-core.md has the measurements.
"""

from __future__ import annotations

from dataclasses import dataclass

from guidance.params import TrackingParams


@dataclass(frozen=True)
class DescentProfile:
    """v(h) and its feed-forward (module docstring); ``band_rate_mps`` 0 = off (the thesis rates)."""

    band_rate_mps: float
    touchdown_rate_mps: float
    flare_gain_per_s: float
    touchdown_height_m: float

    @staticmethod
    def from_params(p: TrackingParams) -> "DescentProfile":
        return DescentProfile(p.low_descent_rate_mps, p.touchdown_rate_mps, p.flare_gain_per_s, p.touchdown_height_m)

    @property
    def on(self) -> bool:
        return self.band_rate_mps > 0.0

    def flare_top_m(self, floor_m: float = 0.0) -> float:
        """Height above the deck where the flare begins (h_0 + (v_band - v_td) / k, h_0 below)."""
        return max(self.touchdown_height_m, floor_m) + max(0.0, self.band_rate_mps - self.touchdown_rate_mps) / self.flare_gain_per_s

    def _v(self, height_m: float, floor_m: float) -> float:
        return self.touchdown_rate_mps + self.flare_gain_per_s * (height_m - max(self.touchdown_height_m, floor_m))

    def rate_mps(self, height_m: float, floor_m: float = 0.0) -> float:
        """Descent speed v(h) (positive down) at the estimated height above the deck.

        ``floor_m``: the lowest height the estimate can follow (a rangefinder's minimum reading, if
        higher than h_td): the flare reaches v_td there.  Below it the estimate sits on the clipped
        reading, and a flare still to be flown there would be flown on a frozen height."""
        return min(self.band_rate_mps, max(self.touchdown_rate_mps, self._v(height_m, floor_m)))

    def accel_ff_mps2(self, height_m: float, descent_mps: float, floor_m: float = 0.0) -> float:
        """Upward acceleration feed-forward inside the flare, 0 on the constant-rate parts:
        k times the vehicle's descent speed ``descent_mps`` (-dh/dt), at most v(h) -- the profile's
        own deceleration at the speed actually flown.  (k v(h) alone assumes the vehicle is on the
        profile: one that has already slowed below it would be lifted.)"""
        v = self._v(height_m, floor_m)
        if not self.touchdown_rate_mps < v < self.band_rate_mps:
            return 0.0
        return self.flare_gain_per_s * min(v, max(0.0, descent_mps))
