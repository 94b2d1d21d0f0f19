"""LANDING_TARGET encoding: one pad observation -> the message each autopilot's own precland consumes.

Pure functions (sensor mode of the daemon and the lockstep harness both use them, so the two
drivers put the same numbers on the wire).  Input is a :class:`estimation.measurements.PadObservation`'s
``p_rel_q0_m`` (P_r of thesis (2.26): pad centre relative to the vehicle's centre of gravity,
in the body-planar frame Q0 = E rotated by the yaw of the attitude at the capture instant).
Every frame conversion goes through :mod:`companion.frames`.

What each autopilot does with the message (read from the firmware, see docs/sensor-mode.md):

- **PX4**, ``src/modules/mavlink/mavlink_receiver.cpp`` ``handle_message_landing_target``:
  ``position_valid`` with ``frame = MAV_FRAME_LOCAL_NED`` -> ``landing_target_pose`` directly
  (``x_abs, y_abs, z_abs`` = the target in the autopilot's local NED frame, ``time_usec`` mapped
  through its timesync); navigator/precland.cpp flies to it.  Any other frame with
  ``position_valid`` is refused ("coordinate frame unsupported").  Without ``position_valid`` the
  angles become an ``irlock_report`` (``pos_x = angle_x``, ``pos_y = angle_y``, stamped at
  *arrival*), which ``landing_target_estimator`` reads as the tangents of a ray in the sensor
  frame, rotates by ``LTEST_SENS_ROT`` (stock 2 = yaw 90 deg) into the body and scales with the
  rangefinder's ``dist_bottom``.  :func:`px4_local_ned` (default) and :func:`px4_irlock_angles`.
- **ArduPilot**, ``libraries/AC_PrecLand/AC_PrecLand_Companion.cpp`` ``handle_msg``:
  ``position_valid`` needs ``frame = MAV_FRAME_BODY_FRD`` and ``distance > 0``; the line of
  sight is ``(x, y, z) / distance`` (body FRD), scaled by ``distance``.  Without
  ``position_valid``: ``(-tan(angle_y), tan(angle_x), 1)`` normalised, scaled by the
  rangefinder.  AC_PrecLand rotates it by the attitude ``PLND_LAG`` before the newest (it ignores
  ``time_usec`` beyond spotting new messages).  :func:`ardupilot_body_frd`.

The ray is expressed in the body axes of ``R_e_q_apply``: the attitude the autopilot will
rotate it with.  PX4 and ArduPilot both apply (nearly) their newest attitude, not the one at the
capture instant, so a sender that knows the newer attitude hands it here and the autopilot's
rotation lands the ray where the camera saw the pad (the capture attitude is the fallback).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from .frames import R_FLU_FRD, enu_to_ned, flu_to_frd, rotation_to_quat_wxyz
from .mavlink_codec import MAVLinkMessage, mavlink

MAV_FRAME_LOCAL_NED = 1
MAV_FRAME_BODY_FRD = 12
LANDING_TARGET_TYPE_VISION_FIDUCIAL = 2

#: PX4's LTEST_SENS_ROT stock value (landing_target_estimator_params.c): IRLOCK yaw 90 deg.
PX4_LTEST_SENS_ROT_DEFAULT = 2


@dataclass(frozen=True)
class LandingTarget:
    """The fields of MAVLink LANDING_TARGET (common.xml), SI units, MAVLink frames."""

    time_usec: int
    frame: int
    angle_x_rad: float
    angle_y_rad: float
    distance_m: float
    x_m: float = 0.0
    y_m: float = 0.0
    z_m: float = 0.0
    q_wxyz: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    position_valid: bool = False
    target_num: int = 0
    type: int = LANDING_TARGET_TYPE_VISION_FIDUCIAL

    @property
    def xyz_m(self) -> np.ndarray:
        return np.array([self.x_m, self.y_m, self.z_m])


def _Rz(yaw_rad: float) -> np.ndarray:
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _yaw(R_e_q: Rotation) -> float:
    M = R_e_q.as_matrix()
    return math.atan2(M[1, 0], M[0, 0])


def rel_enu_from_q0(p_rel_q0_m: np.ndarray, R_e_q_capture: Rotation) -> np.ndarray:
    """P_r from Q0 (E rotated by the capture attitude's yaw) into E (ENU)."""
    return _Rz(_yaw(R_e_q_capture)) @ np.asarray(p_rel_q0_m, dtype=float).reshape(3)


def rel_body_frd(p_rel_e_m: np.ndarray, R_e_q: Rotation) -> np.ndarray:
    """An E (ENU) relative vector in the body axes of ``R_e_q``, FRD (MAVLink's body frame)."""
    return flu_to_frd(R_e_q.inv().apply(np.asarray(p_rel_e_m, dtype=float)))


def _pad_q_body_frd(R_q0_m: Rotation | None, R_e_q_capture: Rotation, R_e_q: Rotation) -> tuple[float, float, float, float]:
    """Pad orientation in body FRD (pad axes FLU -> FRD likewise), w x y z."""
    if R_q0_m is None:
        return (1.0, 0.0, 0.0, 0.0)
    R_e_m = Rotation.from_matrix(_Rz(_yaw(R_e_q_capture))) * R_q0_m
    w, x, y, z = rotation_to_quat_wxyz(R_FLU_FRD * R_e_q.inv() * R_e_m * R_FLU_FRD)
    return (w, x, y, z)


def _below(p_frd: np.ndarray) -> bool:
    # A downward camera only sees what is below it; anything else is a wrong observation.
    return bool(np.all(np.isfinite(p_frd))) and float(p_frd[2]) > 1e-3


def ardupilot_body_frd(p_rel_q0_m: np.ndarray, R_e_q_capture: Rotation, time_usec: int, *,
                       R_e_q_apply: Rotation | None = None, R_q0_m: Rotation | None = None) -> LandingTarget | None:
    """ArduPilot (PLND_TYPE = 1): ``position_valid``, MAV_FRAME_BODY_FRD, x y z from the CG, distance.

    The vector is from the centre of gravity (the observation is already compensated for the
    camera's mount), so PLND_CAM_POS stays at its stock 0.  Angles are filled for tools
    (ArduPilot reads them only without ``position_valid``).  None if the pad is not below.
    """
    R = R_e_q_apply if R_e_q_apply is not None else R_e_q_capture
    p = rel_body_frd(rel_enu_from_q0(p_rel_q0_m, R_e_q_capture), R)
    if not _below(p):
        return None
    d = float(np.linalg.norm(p))
    return LandingTarget(
        time_usec=int(time_usec), frame=MAV_FRAME_BODY_FRD,
        angle_x_rad=math.atan2(float(p[0]), float(p[2])), angle_y_rad=math.atan2(float(p[1]), float(p[2])),
        distance_m=d, x_m=float(p[0]), y_m=float(p[1]), z_m=float(p[2]),
        q_wxyz=_pad_q_body_frd(R_q0_m, R_e_q_capture, R), position_valid=True)


def px4_local_ned(p_rel_q0_m: np.ndarray, R_e_q_capture: Rotation, p_vehicle_ned_m: np.ndarray, time_usec: int, *,
                  R_q0_m: Rotation | None = None) -> LandingTarget | None:
    """PX4: ``position_valid``, MAV_FRAME_LOCAL_NED: the pad in the autopilot's local frame.

    ``p_vehicle_ned_m`` is the vehicle's LOCAL_POSITION_NED at the capture instant (the caller
    interpolates its history), so the sum is where the pad was at ``time_usec``.  The attitude
    enters only through the compensation already in P_r (2.26): no later rotation by PX4.
    """
    p_e = rel_enu_from_q0(p_rel_q0_m, R_e_q_capture)
    p_ned = enu_to_ned(p_e)
    pv = np.asarray(p_vehicle_ned_m, dtype=float).reshape(3)
    if not (np.all(np.isfinite(p_ned)) and np.all(np.isfinite(pv))) or float(p_ned[2]) <= 1e-3:
        return None
    x, y, z = (pv + p_ned).tolist()
    q = (1.0, 0.0, 0.0, 0.0)
    if R_q0_m is not None:
        from .frames import R_enu_flu_to_R_ned_frd

        R_e_m = Rotation.from_matrix(_Rz(_yaw(R_e_q_capture))) * R_q0_m
        w, qx, qy, qz = rotation_to_quat_wxyz(R_enu_flu_to_R_ned_frd(R_e_m))
        q = (w, qx, qy, qz)
    p_frd = rel_body_frd(p_e, R_e_q_capture)
    return LandingTarget(
        time_usec=int(time_usec), frame=MAV_FRAME_LOCAL_NED,
        angle_x_rad=math.atan2(float(p_frd[0]), float(p_frd[2])) if p_frd[2] > 0 else 0.0,
        angle_y_rad=math.atan2(float(p_frd[1]), float(p_frd[2])) if p_frd[2] > 0 else 0.0,
        distance_m=float(np.linalg.norm(p_ned)), x_m=x, y_m=y, z_m=z, q_wxyz=q, position_valid=True)


def px4_sensor_rotation(sens_rot: int) -> np.ndarray:
    """LTEST_SENS_ROT as the matrix sensor -> body (values 0..7: yaw k * 45 deg, PX4 rotation enum)."""
    if not 0 <= int(sens_rot) <= 7:
        raise ValueError(f"LTEST_SENS_ROT {sens_rot}: only the yaw rotations 0..7 are modelled")
    return _Rz(math.radians(45.0 * int(sens_rot)))


def px4_irlock_angles(p_rel_q0_m: np.ndarray, R_e_q_capture: Rotation, time_usec: int, *,
                      R_e_q_apply: Rotation | None = None, sens_rot: int = PX4_LTEST_SENS_ROT_DEFAULT) -> LandingTarget | None:
    """PX4 without ``position_valid``: angle_x / angle_y as landing_target_estimator reads them.

    LTE builds the body ray ``S (pos_x, pos_y, 1)`` with S = LTEST_SENS_ROT, so we send
    ``S^T r / (S^T r)_z`` for the body FRD ray r: tangents, not radians (PX4 copies angle_x
    into irlock_report.pos_x, documented as tan(theta)).  Distance is filled; LTE uses the
    rangefinder's dist_bottom instead.
    """
    R = R_e_q_apply if R_e_q_apply is not None else R_e_q_capture
    p = rel_body_frd(rel_enu_from_q0(p_rel_q0_m, R_e_q_capture), R)
    if not _below(p):
        return None
    s = px4_sensor_rotation(sens_rot).T @ p
    return LandingTarget(
        time_usec=int(time_usec), frame=MAV_FRAME_BODY_FRD, angle_x_rad=float(s[0] / s[2]),
        angle_y_rad=float(s[1] / s[2]), distance_m=float(np.linalg.norm(p)), position_valid=False)


def to_message(lt: LandingTarget) -> MAVLinkMessage:
    """LandingTarget -> pymavlink LANDING_TARGET (MAVLink 2 extension fields included)."""
    return mavlink.MAVLink_landing_target_message(
        int(lt.time_usec) & 0xFFFFFFFFFFFFFFFF, int(lt.target_num), int(lt.frame), float(lt.angle_x_rad),
        float(lt.angle_y_rad), float(lt.distance_m), 0.0, 0.0, float(lt.x_m), float(lt.y_m), float(lt.z_m),
        [float(c) for c in lt.q_wxyz], int(lt.type), 1 if lt.position_valid else 0)


def from_message(msg: MAVLinkMessage) -> LandingTarget | None:
    """pymavlink LANDING_TARGET -> LandingTarget; None for non-finite fields (the receiver drops those)."""
    vals = [float(msg.angle_x), float(msg.angle_y), float(msg.distance)]
    pv = bool(getattr(msg, "position_valid", 0))
    xyz = [float(getattr(msg, k, 0.0)) for k in ("x", "y", "z")]
    q = tuple(float(c) for c in (getattr(msg, "q", None) or (1.0, 0.0, 0.0, 0.0)))
    if not all(math.isfinite(v) for v in vals) or (pv and not all(math.isfinite(v) for v in xyz)):
        return None
    if len(q) != 4 or not all(math.isfinite(c) for c in q):
        q = (1.0, 0.0, 0.0, 0.0)
    return LandingTarget(
        time_usec=int(msg.time_usec), frame=int(msg.frame), angle_x_rad=vals[0], angle_y_rad=vals[1],
        distance_m=vals[2], x_m=xyz[0], y_m=xyz[1], z_m=xyz[2], q_wxyz=q,  # type: ignore[arg-type]
        position_valid=pv, target_num=int(msg.target_num), type=int(getattr(msg, "type", 0)))
