"""Attitude compensation (2.26) and its inverse for windowing (4.2).

(2.26):  [R_Q0^M  P_r; 0 1] = T_Q^Q0 T_C^Q T_M^C

Q0 is E rotated by the vehicle's yaw (body-planar), so T_Q^Q0 is the
vehicle's roll and pitch only.  Pure functions of the attitude *at the
capture instant* (the caller interpolates it from the attitude history).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation


_I3 = np.eye(3)
_I3.setflags(write=False)


def _mat(R: Rotation | np.ndarray) -> np.ndarray:
    return R.as_matrix() if isinstance(R, Rotation) else np.asarray(R, dtype=float)


def yaw_of(R_e_q: Rotation | np.ndarray) -> float:
    """Yaw (ENU, from east, counter-clockwise) of the body x axis projected on the horizontal plane."""
    m = _mat(R_e_q)
    return math.atan2(m[1, 0], m[0, 0])


def R_q0_q(R_e_q: Rotation | np.ndarray) -> np.ndarray:
    """T_Q^Q0's rotation: R_Q0^E R_E^Q with R_E^Q0 = Rz(yaw)."""
    psi = yaw_of(R_e_q)
    c, s = math.cos(psi), math.sin(psi)
    Rz_T = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
    return Rz_T @ _mat(R_e_q)


def compensate(
    R_e_q: Rotation | np.ndarray, R_q_c: np.ndarray, p_q_c_m: np.ndarray, R_c_m: np.ndarray, t_c_m_m: np.ndarray,
    cov_c_m2: np.ndarray, attitude_sigma_rad: float = 0.0, *, R_q0_q_m: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(2.26): camera-frame pad pose -> (P_r in Q0, R_Q0^M, cov of P_r in Q0).

    The covariance adds the effect of an attitude error of ``attitude_sigma_rad``
    (per axis) on the lever arm: sigma^2 (|P|^2 I - P P^T).  ``R_q0_q_m``: ``R_q0_q(R_e_q)`` when the
    caller already has it (the tracker builds it once per frame for the window and this).
    """
    Rq0q = R_q0_q(R_e_q) if R_q0_q_m is None else R_q0_q_m
    A = Rq0q @ np.asarray(R_q_c, float)
    r = A @ np.asarray(t_c_m_m, float)  # the camera-to-pad vector in Q0, used twice below
    p_rel = r + Rq0q @ np.asarray(p_q_c_m, float)
    R_q0_m = A @ np.asarray(R_c_m, float)
    cov = A @ np.asarray(cov_c_m2, float) @ A.T
    if attitude_sigma_rad > 0.0:
        # r r^T as np.outer computes it (r[:, None] * r[None, :]), without its wrapper
        cov = cov + attitude_sigma_rad**2 * (float(r @ r) * _I3 - r[:, None] * r[None, :])
    return p_rel, R_q0_m, 0.5 * (cov + cov.T)


def predicted_in_camera(R_e_q: Rotation | np.ndarray, R_q_c: np.ndarray, p_q_c_m: np.ndarray, p_rel_q0_m: np.ndarray,
                        *, R_q0_q_m: np.ndarray | None = None) -> np.ndarray:
    """(4.2): P_r,C = T_Q^C T_Q0^Q P_r — the predicted pad centre in the camera frame (``R_q0_q_m``: as in
    :func:`compensate`)."""
    p_q = (R_q0_q(R_e_q) if R_q0_q_m is None else R_q0_q_m).T @ np.asarray(p_rel_q0_m, float)
    return np.asarray(R_q_c, float).T @ (p_q - np.asarray(p_q_c_m, float))


def matrix_to_quat_xyzw(R: np.ndarray) -> np.ndarray:
    """Rotation matrix -> unit quaternion (x, y, z, w), Shepperd's method (4x faster than
    ``Rotation.from_matrix``, which is the hot path's largest pure-Python cost)."""
    m = np.asarray(R, float)
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0.0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = np.array([(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s])
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = np.array([0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s])
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = np.array([(m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s])
    else:
        s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = np.array([(m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s, (m[1, 0] - m[0, 1]) / s])
    return q / np.linalg.norm(q)


def euler_zyx(R: np.ndarray) -> tuple[float, float, float]:
    """(yaw, pitch, roll) of a rotation matrix, Z-Y-X intrinsic (pad orientation, Fig 4.11)."""
    yaw, pitch, roll = Rotation.from_matrix(R).as_euler("ZYX")
    return float(yaw), float(pitch), float(roll)
