"""What the airframe can fly: steady airspeed at the tilt limit, ground speed in a wind.

Pure functions of the vehicle model (guidance/params.VehicleModel): mass ``m``,
the body-axis parasitic drag ``mu`` of (2.13), the tilt limit of the inversion
(3.1)-(3.2), the horizontal acceleration clip and the thrust map (4.1).

Steady level flight at tilt ``theta`` into an airspeed ``v``.  Drag acts per
*body* axis on the body-frame airspeed (2.13), as sitl/vehicle.py and
guidance/wind.py model it.  Resolve the forces along the tilted body x axis
(perpendicular to the thrust, which cannot help there): gravity gives
``m g sin(theta)``, drag ``mu_x (v cos(theta))^2`` (the body-x share of a
horizontal airspeed).  Their balance is the largest steady airspeed::

    v_max = sqrt(m g sin(theta) / mu_xy) / cos(theta)

(body-z drag lies along the thrust and only costs thrust:
``T = m g cos(theta) + mu_z (v sin(theta))^2``).  The thesis's level-flight
form ``m g tan(theta) = mu v^2`` is the small-angle limit and under-reads by
~7 % at 30 deg (9.5 vs 10.2 m/s for the Pelican).  ``mu_xy`` is the larger
of mu_x, mu_y: the axis-aligned flow, the worst case (a diagonal flow sees
less drag with the per-axis quadratic of (2.13)).

The effective tilt is the smallest of three limits, each named by the config
key a user changes: ``vehicle.max_tilt_deg``; ``vehicle.max_accel_mps2`` (the
horizontal command clip: tilt ``atan(a_max / g)``); the thrust ceiling
``vehicle.thrust_max`` through (4.1), keeping ``up_margin_mps2`` of vertical
acceleration for the height loop (3.26): ``cos(theta) >= m (g + margin) / T_max``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from guidance.inversion import G_MPS2
from guidance.params import VehicleModel


#: What each limiting config key is called in a message.
LIMIT_NAMES = {"vehicle.max_tilt_deg": "tilt limit", "vehicle.max_accel_mps2": "acceleration limit",
               "vehicle.thrust_max": "thrust ceiling"}


@dataclass(frozen=True)
class Envelope:
    """The airframe's steady limits (see module docstring)."""

    max_airspeed_mps: float
    tilt_deg: float  # effective tilt limit
    limit_key: str  # the config key that sets ``tilt_deg``
    thrust_at_limit_n: float  # thrust needed at the limit (level, v_max): T = m g cos + mu_z (v sin)^2
    thrust_max_n: float  # (4.1) at vehicle.thrust_max

    @property
    def limit_name(self) -> str:
        return LIMIT_NAMES.get(self.limit_key, "limit")

    def describe(self) -> str:
        """E.g. "10.2 m/s at the 30 deg tilt limit (vehicle.max_tilt_deg)"."""
        return f"{self.max_airspeed_mps:.1f} m/s at the {self.tilt_deg:.0f} deg {self.limit_name} ({self.limit_key})"


def max_airspeed_mps(mass_kg: float, mu_xy: float, tilt_rad: float, g: float = G_MPS2) -> float:
    """Largest steady airspeed at tilt ``tilt_rad``: ``sqrt(m g sin / mu) / cos`` (2.13) balanced by tilt."""
    if not (mass_kg > 0 and mu_xy > 0 and 0.0 < tilt_rad < math.pi / 2):
        return 0.0 if tilt_rad <= 0 else math.inf
    return math.sqrt(mass_kg * g * math.sin(tilt_rad) / mu_xy) / math.cos(tilt_rad)


def thrust_map_n(v: VehicleModel, c: float) -> float:
    """(4.1): collective thrust in N for a normalized command ``c``."""
    return v.thrust_map_a * c * c + v.thrust_map_b * c + v.thrust_map_c


def envelope_of(v: VehicleModel, up_margin_mps2: float = 4.0, g: float = G_MPS2) -> Envelope:
    """The effective tilt limit and the steady airspeed it allows (module docstring)."""
    limits = [(math.radians(v.max_tilt_deg), "vehicle.max_tilt_deg"),
              (math.atan(v.max_accel_mps2 / g), "vehicle.max_accel_mps2")]
    t_max = thrust_map_n(v, v.thrust_max)
    need = v.mass_kg * (g + max(0.0, up_margin_mps2))
    if t_max > 0:
        limits.append((math.acos(min(1.0, need / t_max)), "vehicle.thrust_max"))
    tilt, key = min(limits, key=lambda x: x[0])
    mu_xy = float(max(abs(v.drag_coeff_q[0]), abs(v.drag_coeff_q[1])))
    vmax = max_airspeed_mps(v.mass_kg, mu_xy, tilt, g)
    mu_z = abs(float(v.drag_coeff_q[2]))
    thrust = v.mass_kg * g * math.cos(tilt) + mu_z * (vmax * math.sin(tilt)) ** 2 if math.isfinite(vmax) else math.inf
    return Envelope(vmax, math.degrees(tilt), key, thrust, t_max)


def required_airspeed_mps(v_ground_e: np.ndarray, wind_e: np.ndarray | None) -> float:
    """Airspeed to fly ground velocity ``v_ground_e`` (2-D) in the wind ``wind_e``: ``|v - v_w|``."""
    v = np.asarray(v_ground_e, dtype=float)[:2]
    w = np.zeros(2) if wind_e is None else np.asarray(wind_e, dtype=float)[:2]
    return float(math.hypot(*(v - w)))


def max_ground_speed_mps(airspeed_mps: float, direction_e: np.ndarray, wind_e: np.ndarray | None) -> float:
    """Largest ground speed along the unit ``direction_e`` at ``airspeed_mps`` in the wind.

    ``|g d - w| = V``  ->  ``g = w.d + sqrt(V^2 - (w x d)^2)``; ``0`` when the
    cross-wind alone exceeds ``V`` (the track cannot be held at all).
    """
    d = np.asarray(direction_e, dtype=float)[:2]
    n = float(math.hypot(*d))
    if not n > 0:
        return airspeed_mps
    d = d / n
    w = np.zeros(2) if wind_e is None else np.asarray(wind_e, dtype=float)[:2]
    along = float(w @ d)
    cross = float(w[0] * d[1] - w[1] * d[0])
    disc = airspeed_mps * airspeed_mps - cross * cross
    if disc < 0:
        return 0.0
    return max(0.0, along + math.sqrt(disc))


def approach_cap_mps(max_airspeed_mps: float, fraction: float, direction_e: np.ndarray, wind_e: np.ndarray | None,
                     target_speed_mps: float) -> float:
    """The most ground speed the approach may ask for along the target's track ``direction_e``.

    ``fraction`` of the steady airspeed keeps authority for gusts; but when that share cannot even
    match the target's speed (a fast target, a headwind), keeping the margin means never closing,
    i.e. a chase until the timeout, while guidance/feasibility.py aborts only beyond the whole
    envelope.  Then the whole envelope is spent instead: between the two limits the vehicle closes
    slowly at its tilt limit rather than not at all.
    """
    cap = max_ground_speed_mps(fraction * max_airspeed_mps, direction_e, wind_e)
    if math.isfinite(target_speed_mps) and cap <= target_speed_mps:
        cap = max_ground_speed_mps(max_airspeed_mps, direction_e, wind_e)
    return cap


def adapted_v_m(v_m_mps: float, target_speed_mps: float, margin_mps: float, cap_mps: float) -> float:
    """Rendezvous speed for a target at ``target_speed_mps``.

    The programmed ``v_m`` while the target is slower than ``v_m - margin``
    (thesis (3.4)-(3.10) unchanged); otherwise ``target + margin`` so the
    intercept (3.4) exists, but never above ``cap_mps`` (what the airframe can
    sustain along the target's track) and never below the programmed ``v_m``.
    """
    if not (math.isfinite(target_speed_mps) and target_speed_mps > v_m_mps - margin_mps):
        return v_m_mps
    return max(v_m_mps, min(target_speed_mps + margin_mps, cap_mps))


__all__ = ["Envelope", "envelope_of", "max_airspeed_mps", "thrust_map_n", "required_airspeed_mps",
           "max_ground_speed_mps", "approach_cap_mps", "adapted_v_m"]
