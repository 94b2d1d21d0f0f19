"""Touchdown by impact: the surface stopping the vehicle, seen by the accelerometer.

When the feet meet the deck, the deck decelerates the vehicle: for the few milliseconds the gear
takes to stop it, the body-z specific force ``f_z`` (the accelerometer) is far above what the thrust
command produces,

    f_thrust(c) = g F(c) / F(c_hover)          (the thrust map (4.1) around the hover estimate,
                                                 guidance/height.py)

and the excess integrates to the descent speed the deck took away:

    dv_impact = integral over the last window_s of (f_z - f_thrust(c)) dt.

:class:`ImpactDetector` keeps that integral over a sliding window; the Lander calls
``dv_impact >= tracking.impact_dv_mps`` contact evidence, only with the rangefinder at its minimum
(the surface within centimetres: a gust's jolt high above the deck is not a landing): in FINAL, commanded down, it is a touchdown; in DESCENT (a frozen ramp whose vehicle
met the deck anyway) it is FINAL, and in the same step FINAL's touchdown.  Off when the autopilot
does not fly the Lander's thrust (ArduPilot's climb-rate reading: ``Lander.set_thrust_flown``).

Not in the thesis (chapter 3 declares touchdown at the predicted height).  Why it is needed: the
other contact evidence is a *stall* -- the vehicle still for 0.1-0.5 s -- and a vehicle that meets a
flat deck leaning 30 deg into a strong wind is levelled by its legs: the thrust that held it at 30 deg
now points straight up and lifts it off within 0.04 s (campaign_strong_wind seed 8: 0.2 m/s up 0.15 s
after contact, then past the deck's edge).  It is never still; the impact comes first.

A thrust change the rotors have not followed yet is the rule's own error: with a first-order motor
lag tau (sitl: 0.05 s) a thrust drop of df leaves df * tau, one-sided, plus df * the link latency
(about 0.2 m/s for a 4 m/s^2 drop, near the 0.25 m/s of lander_tuned).  FINAL's commands change by
a fraction of that near the deck, and the rangefinder guard keeps the rule to the last centimetres;
the committed campaign's 636 unchanged first contacts say it never fired before contact there.
Not modelled: the lag itself (a lagged command would cut this error), ground effect (a slow bias
near the deck), an impact shorter than one IMU period in a 50 Hz stream.  The hover estimate
low-passes over seconds: over a 0.2 s window its error is a slow bias of a few cm/s.
"""

from __future__ import annotations

import math
from collections import deque

from guidance.height import HoverThrustEstimator
from guidance.inversion import G_MPS2


def thrust_specific_force_mps2(hover: HoverThrustEstimator, command: float) -> float:
    """f_thrust(c) = g F(c) / F(hover): the body-z specific force the command produces (module doc)."""
    f_hover = hover.thrust_map.force(hover.hover)
    if not (f_hover > 0.0 and math.isfinite(command)):
        return math.nan
    return G_MPS2 * hover.thrust_map.force(command) / f_hover


class ImpactDetector:
    """The specific force not explained by the thrust command, integrated over a sliding window."""

    def __init__(self, window_s: float = 0.2) -> None:
        self.window_s = window_s
        self._samples: deque[tuple[float, float]] = deque()  # (t_s, excess * dt [m/s])
        self._sum_mps = 0.0

    def add(self, t_s: float, dt_s: float, f_z_mps2: float, f_thrust_mps2: float) -> None:
        """One IMU sample: the measured body-z specific force and the thrust's share of it."""
        if not (0.0 < dt_s <= 0.1 and math.isfinite(f_z_mps2) and math.isfinite(f_thrust_mps2)):
            return  # a gap or a bad sample: nothing to integrate over
        dv = (f_z_mps2 - f_thrust_mps2) * dt_s
        self._samples.append((t_s, dv))
        self._sum_mps += dv
        self._trim(t_s)

    def dv_mps(self, t_s: float) -> float:
        """The velocity change (m/s, up) over the last window_s that the thrust did not make."""
        self._trim(t_s)
        return self._sum_mps

    def reset(self) -> None:
        self._samples.clear()
        self._sum_mps = 0.0

    def _trim(self, t_s: float) -> None:
        while self._samples and self._samples[0][0] <= t_s - self.window_s:
            self._sum_mps -= self._samples.popleft()[1]
        if not self._samples:
            self._sum_mps = 0.0  # no float residue from a long add / subtract history
