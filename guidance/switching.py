"""Controller switching with integrator seeding (3.19), both directions.

The inertial controllers (rendezvous, acquisition) integrate errors in E; the
relative controller integrates in Q0.  When switching, the integrators are
rotated with the planar yaw rotation R̄_psi (3.19)

    I_r = R̄_psi I_E          (inertial -> relative)
    I_E = R̄_psi^T I_r        (relative -> inertial)

so the control effort that was cancelling the wind carries over.  The
thesis seeds the integrator *values*; the stages have different integral
gains (Table 4.1: K_E,i 0.15, K_r,i 0.3), so seeding the raw value would
change the integral *effort* by their ratio.  These helpers carry the effort
``K_i * I`` across (pass ``k_from == k_to`` for the thesis's literal form).
"""

from __future__ import annotations

import numpy as np

from guidance.inversion import rot2


def rotate_integrator(i_vec: np.ndarray, psi_rad: float, to_relative: bool) -> np.ndarray:
    """(3.19): E -> Q0 (``to_relative``) or Q0 -> E."""
    r = rot2(psi_rad)
    v = np.asarray(i_vec, dtype=float)[:2]
    return r @ v if to_relative else r.T @ v


def seed_integrator(
    i_vec: np.ndarray, psi_rad: float, to_relative: bool, k_i_from: float, k_i_to: float
) -> np.ndarray:
    """Rotate (3.19) and rescale so that ``k_to * I_to == R(k_from * I_from)``."""
    rotated = rotate_integrator(i_vec, psi_rad, to_relative)
    if k_i_to <= 0.0:
        return np.zeros(2)
    return rotated * (k_i_from / k_i_to)
