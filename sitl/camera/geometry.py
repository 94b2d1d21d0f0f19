"""Ground-truth geometry helpers for the camera (tests, benchmarks, the lockstep harness).

Same conventions as everywhere: R_a_b rotates b-vectors into a; Q0 is E
rotated by the vehicle's yaw.  Duplicated (tiny) from vision.compensation on
purpose: the truth must not be computed by the code under test.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation


def camera_pose(R_e_q: Rotation, p_e_q_m: np.ndarray, R_q_c: Rotation, p_q_c_m: np.ndarray) -> tuple[Rotation, np.ndarray]:
    """T_C^E = T_Q^E T_C^Q: the camera's pose from the body's pose and the extrinsic (4.12)."""
    return R_e_q * R_q_c, np.asarray(p_e_q_m, float) + R_e_q.apply(np.asarray(p_q_c_m, float))


def yaw_rotation(R_e_q: Rotation) -> Rotation:
    m = R_e_q.as_matrix()
    return Rotation.from_euler("z", math.atan2(m[1, 0], m[0, 0]))


def true_p_rel_q0(R_e_q: Rotation, p_e_q_m: np.ndarray, p_e_m: np.ndarray) -> np.ndarray:
    """P_r: pad centre minus vehicle CG, in Q0."""
    return yaw_rotation(R_e_q).inv().apply(np.asarray(p_e_m, float) - np.asarray(p_e_q_m, float))


def true_R_q0_m(R_e_q: Rotation, R_e_m: Rotation) -> Rotation:
    return yaw_rotation(R_e_q).inv() * R_e_m


def R_q_c_of(cam) -> Rotation:  # CameraConfig -> Rotation
    return Rotation.from_matrix(np.asarray(cam.R_q_c, float).reshape(3, 3))


def mounted_R_q_c(R_q_c_configured: Rotation, mount_error_deg: tuple[float, float, float] | np.ndarray) -> Rotation:
    """The camera's true mounting rotation: the configured one turned by the scenario's
    ``camera_mount_error_deg`` (roll, pitch, yaw about the camera's own configured axes, issue 12).

    The world renders through this; the tracker keeps the configured extrinsic, as on a vehicle
    whose camera bracket is a little off.
    """
    err = [float(a) for a in mount_error_deg]
    if not any(err):
        return R_q_c_configured
    return R_q_c_configured * Rotation.from_euler("xyz", err, degrees=True)
