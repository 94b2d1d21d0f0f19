"""Keep the pad in a body-fixed camera's view while leaning into the wind.

The camera looks along body -z.  Holding station in a wind the vehicle leans
into it (thrust axis tilted upwind, so the camera looks downwind) by ``theta`` with ``tan(theta) = |u_f| / g`` (the steady drag
feed-forward (3.3), guidance/inversion.tilted_drag_feedforward), so the pad
directly below appears ``theta`` off the optical axis: at 10 m/s of wind
~31 deg, the edge of a 65 deg view, and the pad is lost although the vehicle
is right above it (the strong-wind campaign's failure).  Regulating
P_r (3.15) (pad minus vehicle) to ``-fraction * h * u_f / g`` instead of
zero puts the pad that fraction of the way towards the image centre: the
vehicle sits upwind of the pad by ``fraction * h * tan(theta)``.  Only the
lean beyond ``free_tilt`` is compensated (with fraction 1 the pad then sits
``free_tilt`` off the axis), so moderate winds keep the thesis's behaviour.  The offset shrinks with the height
and is zero on the deck, so the touchdown point is unchanged.
"""

from __future__ import annotations

import math

import numpy as np

from guidance.inversion import G_MPS2


def view_offset_q0(height_m: float, u_f_q0: np.ndarray, fraction: float, max_offset_m: float,
                   free_tilt_rad: float = 0.0) -> np.ndarray:
    """Reference for P_r (Q0, 2-D): ``-fraction * h * (tan(theta) - tan(theta_free))+ * u_f / |u_f|``.

    ``u_f_q0`` points where the vehicle leans (upwind); the camera looks the other way.  Only
    the lean beyond ``free_tilt_rad`` is compensated: a moderate wind keeps the pad well
    inside the view and the thesis's "P_r to zero" unchanged.  At most ``max_offset_m`` long.
    """
    # Scalar math on the two components (the same operations as on the 2-vector): every control step.
    ux, uy = float(u_f_q0[0]), float(u_f_q0[1])
    if not (fraction > 0 and math.isfinite(height_m) and height_m > 0 and math.isfinite(ux) and math.isfinite(uy)):
        return np.zeros(2)
    nu = math.hypot(ux, uy)
    excess = nu / G_MPS2 - math.tan(max(0.0, free_tilt_rad))  # tan(theta) - tan(theta_free)
    if not (nu > 0 and excess > 0):
        return np.zeros(2)
    k = -fraction * height_m * excess
    ox, oy = k * ux / nu, k * uy / nu
    n = math.hypot(ox, oy)
    if n > max_offset_m > 0:
        r = max_offset_m / n
        ox, oy = ox * r, oy * r
    return np.array([ox, oy])


__all__ = ["view_offset_q0"]
