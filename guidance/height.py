"""Height control (3.26), the thrust map (4.1) and its inverse, online hover-thrust estimate.

(3.26) is written as a vertical *acceleration* demand here,

    a_z = K_z,p e_z + K_z,i int(e_z) + K_z,d de_z        (+ g from T_nom = m g)

and :func:`guidance.inversion.invert` turns (u_x, u_y, a_z) into roll, pitch
and the specific thrust ``|a|`` (which is the ``1 / (cos phi cos theta)``
boost of (3.26)).  The specific thrust becomes a normalized command through
the thrust map:

* ``quadratic``: the shape of (4.1), ``F(c) = a c^2 + b c + k0``, rescaled so
  that F(hover) = m g.  Its inverse is the positive root of the quadratic.
* ``linear``: ``F(c) = m g c / hover`` (PX4 and ArduPilot both scale their
  collective this way around MPC_THR_HOVER / MOT_THST_HOVER).

The hover command is unknown on a new vehicle and drifts with the battery,
so it is estimated online from the measured specific force along body z,
``f_z = g F(c) / F(hover)``, solved for ``hover`` and low-passed.
For ArduPilot's default reading of thrust as a climb rate the same intent is
also given as ``climb_rate_mps``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from guidance.inversion import G_MPS2
from guidance.params import HeightParams, VehicleModel


@dataclass(frozen=True)
class ThrustMap:
    """(4.1) u_z = a c^2 + b c + k0, or a linear map; only the shape matters (see module doc)."""

    a: float = 23.133
    b: float = 21.646
    k0: float = -0.492
    kind: str = "quadratic"

    def force(self, c: float) -> float:
        """(4.1): command -> thrust [N] (for the quadratic kind), or the command itself (linear)."""
        if self.kind == "linear":
            return c
        return self.a * c * c + self.b * c + self.k0

    def command(self, f: float) -> float:
        """Inverse of (4.1): thrust -> command (positive root), clipped to 0..1."""
        if self.kind == "linear":
            return min(1.0, max(0.0, f))
        if abs(self.a) < 1e-12:
            c = (f - self.k0) / self.b
        else:
            disc = self.b * self.b - 4.0 * self.a * (self.k0 - f)
            if disc < 0.0:
                return 0.0
            c = (-self.b + math.sqrt(disc)) / (2.0 * self.a)
        return min(1.0, max(0.0, c))

    @staticmethod
    def from_vehicle(v: VehicleModel) -> "ThrustMap":
        return ThrustMap(v.thrust_map_a, v.thrust_map_b, v.thrust_map_c, v.thrust_map)


@dataclass
class HoverThrustEstimator:
    """Hover command from measured body-z specific force while airborne (low-pass, time constant tau)."""

    thrust_map: ThrustMap
    hover: float
    tau_s: float
    lo: float = 0.05
    hi: float = 0.95

    def normalized(self, specific_thrust_mps2: float) -> float:
        """Specific thrust (m/s^2 along body z) -> normalized command with the current hover estimate."""
        f_hover = self.thrust_map.force(self.hover)
        return self.thrust_map.command(f_hover * specific_thrust_mps2 / G_MPS2)

    def update(self, dt_s: float, command: float, measured_fz_mps2: float) -> None:
        """One measurement: the command that was applied and the body-z specific force it produced."""
        if not (dt_s > 0 and math.isfinite(command) and math.isfinite(measured_fz_mps2)):
            return
        if measured_fz_mps2 < 0.3 * G_MPS2 or command < 0.05:
            return  # on the ground / free fall: says nothing about hover thrust
        f_c = self.thrust_map.force(command)
        if f_c <= 0:
            return
        # f_z = g F(c) / F(h)  ->  F(h) = g F(c) / f_z
        h_inst = self.thrust_map.command(G_MPS2 * f_c / measured_fz_mps2)
        if not self.lo <= h_inst <= self.hi:
            return
        alpha = min(1.0, dt_s / self.tau_s)
        self.hover += alpha * (h_inst - self.hover)


@dataclass
class HeightController:
    """PID on height (3.26) -> vertical acceleration demand; plus a climb-rate form for ArduPilot."""

    params: HeightParams
    integral: float = 0.0

    def update(self, dt_s: float, z_cmd: float, z: float, dz_cmd: float, dz: float, integrate: bool = True,
               accel_ff_mps2: float = 0.0) -> float:
        """(3.26) as an acceleration demand; ``accel_ff_mps2`` is the command's own acceleration (a
        flare's deceleration, guidance/descent_profile.py), added before the bound."""
        p = self.params
        e = z_cmd - z
        de = dz_cmd - dz
        if not (math.isfinite(e) and math.isfinite(de)):
            return 0.0
        if integrate and dt_s > 0 and p.k_z_i > 0:
            lim = p.integrator_limit_mps2 / p.k_z_i
            self.integral = max(-lim, min(lim, self.integral + e * dt_s))
        a = p.k_z_p * e + p.k_z_i * self.integral + p.k_z_d * de
        if accel_ff_mps2:
            a += accel_ff_mps2
        return max(-p.max_down_accel_mps2, min(p.max_up_accel_mps2, a))

    def climb_rate(self, z_cmd: float, z: float, dz_cmd: float, pad_climb_rate_mps: float = 0.0) -> float:
        """ArduPilot thrust-as-climb-rate intent: command ramp + P on the height error, bounded.

        z, z_cmd and dz_cmd are above the pad; the autopilot holds the *vehicle's* climb rate, so the
        pad's own (a heaving deck: the height filter's w) is added."""
        p = self.params
        w = pad_climb_rate_mps if math.isfinite(pad_climb_rate_mps) else 0.0
        v = dz_cmd + p.climb_rate_gain * (z_cmd - z) + w
        if not math.isfinite(v):
            return 0.0
        return max(-p.max_descent_rate_mps, min(p.max_climb_rate_mps, v))

    def climb_rate_to_thrust(self, climb_rate_mps: float) -> float:
        """ArduPilot's default mapping: 0.5 = hold, 0..1 -> -max descent .. +max climb."""
        p = self.params
        if climb_rate_mps >= 0:
            return 0.5 + 0.5 * min(1.0, climb_rate_mps / p.max_climb_rate_mps)
        return 0.5 - 0.5 * min(1.0, -climb_rate_mps / p.max_descent_rate_mps)
