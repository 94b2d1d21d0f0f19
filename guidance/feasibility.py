"""Fail fast when the landing is beyond the airframe: a target too fast, a wind too strong.

To land, the vehicle must at least ride with the target: fly its ground
velocity ``v_s`` in the wind ``v_w``, i.e. an airspeed ``|v_s - v_w|``
(guidance/envelope.py).  When that is above the steady airspeed the tilt
limit allows, no gain will ever catch or hold the pad; the honest outcome is
an ABORT that names the numbers and the config key, not a 150 s timeout.

Robust to a spike: the target CV filter's velocity (4.3.1, already NIS-gated
against GPS glitches) is low-passed with ``tau_s`` and the wind estimate
(guidance/wind.py) with the longer ``wind_tau_s`` (the mean wind decides
feasibility; a gust passes), and only a condition that holds continuously
for ``hold_s`` aborts; the wind is judged only after ``wind_tau_s`` of it
(before that the target's speed alone: a tailwind cannot rescue a target
faster than the airframe in the first seconds).
The lander acts on the answer only in RENDEZVOUS and ACQUISITION: while the
pad is tracked the vehicle is demonstrably keeping up.  A stale or missing target velocity
resets the timer rather than aborting (stale data has its own abort).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from guidance.envelope import Envelope, required_airspeed_mps
from guidance.params import FeasibilityParams


@dataclass
class FeasibilityMonitor:
    params: FeasibilityParams
    envelope: Envelope
    v_s_e: np.ndarray | None = None  # low-passed target velocity (tau_s)
    wind_e: np.ndarray | None = None  # low-passed wind (wind_tau_s: the mean, not a gust)
    required_mps: float | None = None  # |v_s - v_w| of the two
    t_s: float | None = None
    t0_s: float | None = None  # first sample
    since_s: float | None = None  # start of the current infeasible stretch
    judged_mps: float = 0.0  # the airspeed judged at the last update (wind left out until wind_tau_s)
    wind_judged: bool = False

    def reset(self) -> None:
        self.v_s_e = self.wind_e = self.required_mps = self.t_s = self.t0_s = self.since_s = None
        self.judged_mps, self.wind_judged = 0.0, False

    @property
    def limit_mps(self) -> float:
        """Airspeed above which a landing is called infeasible."""
        return self.params.airspeed_fraction * self.envelope.max_airspeed_mps

    @property
    def target_speed_mps(self) -> float:
        return 0.0 if self.v_s_e is None else float(math.hypot(*self.v_s_e))

    @property
    def wind_mps(self) -> float:
        return 0.0 if self.wind_e is None else float(math.hypot(*self.wind_e))

    def update(self, t_s: float, v_s_e: np.ndarray | None, wind_e: np.ndarray | None) -> str:
        """One control step; returns an abort reason, or "" while the landing is feasible."""
        p = self.params
        if not p.enabled:
            return ""
        v_s = None if v_s_e is None else np.asarray(v_s_e, dtype=float)[:2]
        if v_s is None or not np.all(np.isfinite(v_s)):
            self.since_s = None
            return ""
        w = np.zeros(2) if wind_e is None else np.asarray(wind_e, dtype=float)[:2]
        if self.v_s_e is None or self.t_s is None or self.t0_s is None:
            self.v_s_e, self.wind_e, self.t0_s = v_s.copy(), w.copy(), t_s
        else:
            dt = t_s - self.t_s
            if dt <= 0:
                return ""
            # A running mean until a full time constant of data, then the low-pass: the first
            # sample (a gust, or the wind estimate's own start-up) must not stand for the mean.
            age = t_s - self.t0_s
            self.v_s_e = self.v_s_e + min(1.0, dt / min(p.tau_s, age)) * (v_s - self.v_s_e)
            self.wind_e = self.wind_e + min(1.0, dt / min(p.wind_tau_s, age)) * (w - self.wind_e)
        self.t_s = t_s
        self.required_mps = required_airspeed_mps(self.v_s_e, self.wind_e)
        # The wind is judged only after a full wind_tau_s of it (before that: the target alone).
        self.wind_judged = t_s - self.t0_s >= p.wind_tau_s
        judged = self.required_mps if self.wind_judged else required_airspeed_mps(self.v_s_e, None)
        self.judged_mps = judged
        if judged <= self.limit_mps:
            self.since_s = None
            return ""
        if self.since_s is None:
            self.since_s = t_s
        if t_s - self.since_s < p.hold_s:
            return ""
        return self.reason()

    def reason(self) -> str:
        """The abort message: the numbers and the key to change."""
        env = self.envelope
        lim = self.limit_mps
        frac = "" if self.params.airspeed_fraction >= 1.0 else (
            f" ({self.params.airspeed_fraction:.0%} of {env.max_airspeed_mps:.1f} m/s, feasibility.airspeed_fraction)")
        at = f"{lim:.1f} m/s at the {env.tilt_deg:.0f} deg {env.limit_name}{frac} ({env.limit_key})"
        need = self.judged_mps
        if not self.wind_judged or self.wind_mps < 0.5 * self.target_speed_mps:
            extra = f" in {self.wind_mps:.1f} m/s of wind" if self.wind_judged and self.wind_mps >= 0.5 else ""
            return (f"target at {self.target_speed_mps:.1f} m/s is faster than this airframe's {at}"
                    f"{extra}: needs {need:.1f} m/s of airspeed for {self.params.hold_s:.0f} s")
        return (f"wind {self.wind_mps:.1f} m/s over a target moving at {self.target_speed_mps:.1f} m/s needs "
                f"{need:.1f} m/s of airspeed for {self.params.hold_s:.0f} s, beyond this airframe's {at}")


__all__ = ["FeasibilityMonitor"]
