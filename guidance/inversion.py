"""Roll / pitch inversion (3.1)-(3.2) with a tilt limit, and the drag feed-forward (3.3).

Sign convention.  precland's body frame is FLU and attitudes compose as
``R_e_q = Rz(psi) Ry(theta) Rx(phi)`` (3-2-1, right-handed).  The thrust axis
z_Q expressed in the body-planar frame Q0 is then
``(sin(theta) cos(phi), -sin(phi), cos(theta) cos(phi))``, so a *positive*
roll accelerates towards -y (right) and a positive pitch towards +x.  The
thesis writes (3.1) as ``phi = asin(m u_y / u_z)`` and (3.2) as
``theta = -asin(m u_x / (u_z cos phi))``: the same magnitudes with its own
angle signs.  Here:

    phi_d   = -asin(u_y / a_t)                 (3.1)
    theta_d =  asin(u_x / (a_t cos phi_d))     (3.2)

with ``a_t = u_z / m`` the specific collective thrust.  :func:`invert`
solves (3.1)-(3.2) together with the height law's vertical requirement
(3.26) exactly, so the commanded thrust vector equals the desired
acceleration plus gravity.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

G_MPS2 = 9.80665


@dataclass(frozen=True)
class Inversion:
    """Attitude + specific thrust that realise a desired acceleration."""

    roll_rad: float
    pitch_rad: float
    specific_thrust_mps2: float  # u_z / m along body z
    tilt_limited: bool


def roll_pitch_from_accel(u_x: float, u_y: float, a_t: float) -> tuple[float, float]:
    """(3.1)-(3.2): desired Q0 horizontal accelerations -> roll, pitch for specific thrust ``a_t``.

    Arguments outside the arcsine domain are clipped (the demand is unreachable
    with that thrust; the closest tilt is returned rather than NaN).
    """
    if not a_t > 0.0:
        return 0.0, 0.0
    phi = -math.asin(max(-1.0, min(1.0, u_y / a_t)))
    c = a_t * math.cos(phi)
    theta = math.asin(max(-1.0, min(1.0, u_x / c))) if c > 0 else 0.0
    return phi, theta


def accel_from_attitude(roll_rad: float, pitch_rad: float, a_t: float) -> np.ndarray:
    """Forward model (2.9) without drag: Q0 acceleration from roll, pitch and specific thrust."""
    sphi, cphi = math.sin(roll_rad), math.cos(roll_rad)
    sth, cth = math.sin(pitch_rad), math.cos(pitch_rad)
    return np.array([a_t * sth * cphi, -a_t * sphi, a_t * cth * cphi - G_MPS2])


def invert(u_x: float, u_y: float, a_z: float, max_tilt_rad: float) -> Inversion:
    """Desired Q0 acceleration (u_x, u_y, vertical a_z) -> roll, pitch, specific thrust.

    The thrust vector must be ``(u_x, u_y, g + a_z)``; its magnitude is the
    specific thrust (equivalent to (3.26)'s ``1 / (cos phi cos theta)`` boost)
    and its direction gives (3.1)-(3.2).  If it tilts more than
    ``max_tilt_rad`` the horizontal part is scaled down (vertical priority:
    never trade altitude for a horizontal demand).
    """
    vals = (u_x, u_y, a_z)
    if not all(math.isfinite(v) for v in vals):
        # Safe fallback: level, hover thrust.  A NaN demand must never reach the autopilot.
        return Inversion(0.0, 0.0, G_MPS2, True)
    vz = max(G_MPS2 + a_z, 0.1 * G_MPS2)  # never command thrust through zero (no inverted flight)
    h = math.hypot(u_x, u_y)
    limited = False
    max_h = vz * math.tan(max_tilt_rad)
    if h > max_h:
        s = max_h / h
        u_x, u_y, h = u_x * s, u_y * s, max_h
        limited = True
    a_t = math.sqrt(h * h + vz * vz)
    phi, theta = roll_pitch_from_accel(u_x, u_y, a_t)
    return Inversion(phi, theta, a_t, limited)


def drag_feedforward(v_d_e: np.ndarray, drag_coeff_e: np.ndarray, mass_kg: float) -> np.ndarray:
    """(3.3): acceleration that balances parasitic drag at the desired velocity.

    ``u_f = sgn(v_d) * mu * v_d^2 / m``.  As in the thesis the desired ground
    velocity stands in for the airspeed (no wind estimate); the integrators
    absorb the rest.  Works for 2-D or 3-D vectors.
    """
    v = np.asarray(v_d_e, dtype=float)
    mu = np.asarray(drag_coeff_e, dtype=float)[: v.shape[-1]]
    out = np.sign(v) * mu * v * v / mass_kg
    return np.where(np.isfinite(out), out, 0.0)


def tilted_drag_feedforward(v_air_e: np.ndarray, drag_coeff_e: np.ndarray, mass_kg: float, g: float = G_MPS2) -> np.ndarray:
    """(3.3) for a tilted vehicle: the horizontal command that holds airspeed ``v_air_e`` (2-D) steady.

    Drag acts per body axis (2.13).  Leaning at ``theta`` into a horizontal
    airspeed ``v`` the body x axis sees ``v cos(theta)``, and along it gravity's
    share must balance the drag: ``m g sin(theta) = mu v^2 cos(theta)^2``
    (guidance/envelope.py).  With ``k = mu v^2 / (m g)`` (the level (3.3) over
    g) that is ``k s^2 + s - k = 0`` for ``s = sin(theta)``; the command the
    inversion (3.1)-(3.2) turns into that tilt is ``g tan(theta)``.  Equal to
    (3.3) for small ``k`` (``g tan = g k (1 - k^2 / 2 + ...)``); (3.3) itself
    overdrives by 14 % at 10.5 m/s for the Pelican, i.e. a steady offset
    upwind that the tracking loop's conditional integrator never removes.
    The per-axis direction of (3.3) is kept; only its magnitude is corrected.
    """
    # drag_feedforward's numbers, per axis in scalar math (it runs several times per control step
    # and numpy's per-call overhead on 2-vectors was most of its cost).
    ux = _drag_ff_axis(float(v_air_e[0]), float(drag_coeff_e[0]), mass_kg)
    uy = _drag_ff_axis(float(v_air_e[1]), float(drag_coeff_e[1]), mass_kg)
    n = math.hypot(ux, uy)
    k = n / g
    if not (k > 1e-9 and math.isfinite(k)):
        return np.array([ux, uy])
    s = (math.sqrt(1.0 + 4.0 * k * k) - 1.0) / (2.0 * k)  # the root in [0, 1)
    f = g * s / math.sqrt(1.0 - s * s) / n
    return np.array([ux * f, uy * f])


def _drag_ff_axis(v: float, mu: float, mass_kg: float) -> float:
    """One axis of :func:`drag_feedforward`: sgn(v) mu v^2 / m, 0 where not finite (same operation order)."""
    sgn = 1.0 if v > 0.0 else (-1.0 if v < 0.0 else (0.0 if v == 0.0 else math.nan))
    out = sgn * mu * v * v / mass_kg
    return out if math.isfinite(out) else 0.0


def rot2(psi: float) -> np.ndarray:
    """The thesis's planar rotation R̄_psi = [[cos, sin], [-sin, cos]]: E -> Q0 for yaw psi."""
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, s], [-s, c]])


def rot2_apply(psi: float, x: float, y: float) -> tuple[float, float]:
    """R̄_psi (x, y) in scalar math: ``rot2(psi) @ [x, y]`` without building the matrix."""
    c, s = math.cos(psi), math.sin(psi)
    return c * x + s * y, -s * x + c * y
