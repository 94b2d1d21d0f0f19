"""Small numpy rotation helpers for the code that runs at IMU rate.

scipy's ``Rotation`` is the public currency of the measurement types (and
stays so), but building one costs 20-80 us and ``apply`` / ``as_matrix``
another 5-20 us each through its array-API layer; the estimators touch an
attitude several times per IMU sample.  These helpers give the same numbers
(scipy's own formulas, equal to rounding) from a plain quaternion or matrix.

Quaternions here are scalar-last (x, y, z, w), as ``Rotation.as_quat()``.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation


def quat_to_matrix(q_xyzw: np.ndarray) -> np.ndarray:
    """3x3 matrix of a quaternion (normalised first, as ``Rotation.from_quat``); scipy's as_matrix formula."""
    x, y, z, w = q_xyzw.tolist() if isinstance(q_xyzw, np.ndarray) else (float(c) for c in q_xyzw)
    n = math.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x / n, y / n, z / n, w / n
    x2, y2, z2, w2 = x * x, y * y, z * z, w * w
    xy, zw, xz, yw, yz, xw = x * y, z * w, x * z, y * w, y * z, x * w
    return np.array([
        [x2 - y2 - z2 + w2, 2 * (xy - zw), 2 * (xz + yw)],
        [2 * (xy + zw), -x2 + y2 - z2 + w2, 2 * (yz - xw)],
        [2 * (xz - yw), 2 * (yz + xw), -x2 - y2 + z2 + w2],
    ])


def rotation_from_euler_zyx(yaw: float, pitch: float, roll: float) -> Rotation:
    """``Rotation.from_euler("ZYX", [yaw, pitch, roll])`` via its quaternion (from_euler costs ~2x from_quat)."""
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    return Rotation.from_quat([cy * cp * sr - sy * sp * cr, cy * sp * cr + sy * cp * sr,
                               sy * cp * cr - cy * sp * sr, cy * cp * cr + sy * sp * sr])


def as_matrix(R: Rotation | np.ndarray) -> np.ndarray:
    """The 3x3 matrix of ``R``: a scipy Rotation, or already a matrix (returned as is)."""
    return R if isinstance(R, np.ndarray) else R.as_matrix()


def yaw_from_matrix(M: np.ndarray) -> float:
    """Heading psi (Z-Y-X Euler) of an ENU/FLU attitude matrix, radians."""
    return math.atan2(M[1, 0], M[0, 0])


__all__ = ["quat_to_matrix", "rotation_from_euler_zyx", "as_matrix", "yaw_from_matrix"]
