"""MAVLink messages <-> the landing core's measurement and command types.

Pure functions.  Every frame conversion goes through :mod:`companion.frames`
(NED/FRD on the wire, ENU/FLU inside).  Times: a message's own
``time_boot_ms`` / ``time_usec`` (autopilot boot clock) is mapped to the
companion clock by the caller's ``to_local`` (``TimeSync.to_local``); when that
returns ``None`` (not converged) the conversion returns ``None`` too: an
untrusted timestamp is worse than no sample.  A message with non-finite or
impossible fields also gives ``None`` (counted by the caller), never a sample
with NaN inside.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np
from scipy.spatial.transform import Rotation

from estimation.rotations import rotation_from_euler_zyx
from estimation.measurements import (
    AttitudeSample,
    BaroSample,
    ImuSample,
    LandedStateSample,
    RangeSample,
    Setpoint,
    TargetGpsSample,
    VehicleNavSample,
)

from .frames import GeoRef, R_e_q_to_mavlink_quat, frd_to_flu, mavlink_quat_to_R_e_q, ned_to_enu
from .mavlink_codec import MAVLinkMessage, mavlink

ToLocal = Callable[[float], "float | None"]  # autopilot seconds -> companion seconds

G_MPS2 = 9.80665
# ISA lapse near sea level; enough for relative altitude over tens of metres.
_ISA_T0_K = 288.15
_ISA_L_KPM = 0.0065
_ISA_EXP = 1.0 / 5.25588


def _finite(*vals: float) -> bool:
    return all(math.isfinite(float(v)) for v in vals)


def attitude_from_quaternion(msg: MAVLinkMessage, to_local: ToLocal) -> AttitudeSample | None:
    """ATTITUDE_QUATERNION (FRD->NED, rates FRD) -> AttitudeSample (ENU/FLU)."""
    q = (msg.q1, msg.q2, msg.q3, msg.q4)
    rates = (msg.rollspeed, msg.pitchspeed, msg.yawspeed)
    if not _finite(*q, *rates):
        return None
    n = math.sqrt(sum(c * c for c in q))
    if not 0.9 < n < 1.1:
        return None
    t = to_local(msg.time_boot_ms * 1e-3)
    if t is None:
        return None
    # repr_offset_q (a display offset for tailsitters) is not applied: it is zero on a multicopter.
    return AttitudeSample(t_s=t, R_e_q=mavlink_quat_to_R_e_q([c / n for c in q]), rates_q_radps=frd_to_flu(np.array(rates)))


def imu_from_highres(msg: MAVLinkMessage, to_local: ToLocal) -> ImuSample | None:
    """HIGHRES_IMU (FRD, m/s^2 and rad/s) -> ImuSample (FLU).

    MAVLink's accelerometer reading is specific force in FRD: about
    [0, 0, -g] at rest, which becomes [0, 0, +g] in FLU (thesis 2.19).
    """
    acc = (msg.xacc, msg.yacc, msg.zacc)
    gyr = (msg.xgyro, msg.ygyro, msg.zgyro)
    if not _finite(*acc, *gyr):
        return None
    t = to_local(msg.time_usec * 1e-6)
    if t is None:
        return None
    return ImuSample(t_s=t, accel_q_mps2=frd_to_flu(np.array(acc)), gyro_q_radps=frd_to_flu(np.array(gyr)))


def nav_from_local_position(msg: MAVLinkMessage, to_local: ToLocal) -> VehicleNavSample | None:
    """LOCAL_POSITION_NED -> VehicleNavSample in ENU about the autopilot's local origin."""
    p = (msg.x, msg.y, msg.z)
    v = (msg.vx, msg.vy, msg.vz)
    if not _finite(*p, *v):
        return None
    t = to_local(msg.time_boot_ms * 1e-3)
    if t is None:
        return None
    return VehicleNavSample(t_s=t, p_e_m=ned_to_enu(np.array(p)), v_e_mps=ned_to_enu(np.array(v)))


def _global_fields(msg: MAVLinkMessage) -> tuple[float, float, float, np.ndarray] | None:
    lat, lon = msg.lat * 1e-7, msg.lon * 1e-7
    alt = msg.alt * 1e-3
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0) or (msg.lat == 0 and msg.lon == 0):
        return None  # (0, 0) is how autopilots say "no fix yet"
    v_ned = np.array([msg.vx, msg.vy, msg.vz], dtype=float) * 0.01
    return lat, lon, alt, ned_to_enu(v_ned)


def nav_from_global_position(msg: MAVLinkMessage, ref: GeoRef, to_local: ToLocal) -> VehicleNavSample | None:
    """Vehicle GLOBAL_POSITION_INT -> VehicleNavSample in ENU about ``ref`` (home).

    Used rather than LOCAL_POSITION_NED so that the vehicle and the target
    (which only reports lat/lon) share one local frame.
    """
    f = _global_fields(msg)
    if f is None:
        return None
    t = to_local(msg.time_boot_ms * 1e-3)
    if t is None:
        return None
    lat, lon, alt, v = f
    return VehicleNavSample(t_s=t, p_e_m=ref.to_enu(lat, lon, alt), v_e_mps=v)


def target_from_global_position(msg: MAVLinkMessage, ref: GeoRef, t_rx_s: float) -> TargetGpsSample | None:
    """The target vehicle's GLOBAL_POSITION_INT -> TargetGpsSample.

    The target's ``time_boot_ms`` is the target's own boot clock, which we do
    not synchronise with, so the sample is stamped with its arrival time: GPS
    latency (~0.1 s) is small against the GPS bias (thesis 2.23) it carries.
    """
    f = _global_fields(msg)
    if f is None:
        return None
    lat, lon, alt, v = f
    return TargetGpsSample(t_s=t_rx_s, p_e_m=ref.to_enu(lat, lon, alt), v_e_mps=v)


def target_from_follow_target(msg: MAVLinkMessage, ref: GeoRef, t_rx_s: float) -> TargetGpsSample | None:
    """FOLLOW_TARGET (lat/lon degE7, alt m AMSL, vel m/s NED when est_capabilities bit 1) -> TargetGpsSample."""
    lat, lon, alt = msg.lat * 1e-7, msg.lon * 1e-7, float(msg.alt)
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0) or (msg.lat == 0 and msg.lon == 0) or not _finite(alt):
        return None
    v = None
    if int(msg.est_capabilities) & 0b10 and _finite(*msg.vel):
        v = ned_to_enu(np.array(msg.vel, dtype=float))
    return TargetGpsSample(t_s=t_rx_s, p_e_m=ref.to_enu(lat, lon, alt), v_e_mps=v)


def georef_from_home(msg: MAVLinkMessage) -> GeoRef | None:
    """HOME_POSITION -> the local tangent plane all positions are expressed in."""
    lat, lon, alt = msg.latitude * 1e-7, msg.longitude * 1e-7, msg.altitude * 1e-3
    if (msg.latitude == 0 and msg.longitude == 0) or not (-90 <= lat <= 90 and -180 <= lon <= 180):
        return None
    return GeoRef(lat, lon, alt)


def georef_from_global(msg: MAVLinkMessage) -> GeoRef | None:
    """Fallback reference (first vehicle fix) when HOME_POSITION never comes: at the vehicle, at ground."""
    f = _global_fields(msg)
    if f is None:
        return None
    lat, lon, alt, _ = f
    return GeoRef(lat, lon, alt - msg.relative_alt * 1e-3)


def baro_from_altitude(msg: MAVLinkMessage, to_local: ToLocal, mono_ref_m: float = 0.0) -> BaroSample | None:
    """ALTITUDE.altitude_monotonic (the barometric altitude) - ``mono_ref_m`` -> BaroSample.

    ``altitude_relative`` would be the autopilot's *fused* height, which already
    reaches the core through GLOBAL_POSITION_INT; the height filter (3.20)-(3.25)
    wants the raw, drifting barometer (2.24) so that its b_baro state means what
    it says.  ``mono_ref_m`` (fixed once by the caller) makes it height above home.
    """
    a = float(msg.altitude_monotonic) - mono_ref_m
    if not _finite(a) or abs(a) > 1e5:
        return None
    t = to_local(msg.time_usec * 1e-6)
    if t is None:
        return None
    return BaroSample(t_s=t, alt_m=a)


def pressure_altitude_m(p_hpa: float, p_ref_hpa: float) -> float:
    """Altitude of pressure ``p`` above the level of ``p_ref`` (ISA troposphere)."""
    return _ISA_T0_K / _ISA_L_KPM * (1.0 - (p_hpa / p_ref_hpa) ** _ISA_EXP)


def reference_pressure_hpa(p_hpa: float, alt_above_ref_m: float) -> float:
    """The pressure at the reference level, given pressure ``p`` measured ``alt`` above it (inverse of the above)."""
    return p_hpa / (1.0 - alt_above_ref_m * _ISA_L_KPM / _ISA_T0_K) ** (1.0 / _ISA_EXP)


def baro_from_scaled_pressure(msg: MAVLinkMessage, p_ref_hpa: float, to_local: ToLocal) -> BaroSample | None:
    """SCALED_PRESSURE (hPa) -> altitude above the reference pressure's level (home, on the ground)."""
    p = float(msg.press_abs)
    if not _finite(p) or not 100.0 < p < 1200.0 or not p_ref_hpa > 0:
        return None
    t = to_local(msg.time_boot_ms * 1e-3)
    if t is None:
        return None
    return BaroSample(t_s=t, alt_m=pressure_altitude_m(p, p_ref_hpa))


def range_from_distance_sensor(msg: MAVLinkMessage, to_local: ToLocal) -> RangeSample | None:
    """DISTANCE_SENSOR (cm) -> RangeSample; only downward sensors; out of range -> ``distance_m=None``."""
    if int(msg.orientation) != mavlink.MAV_SENSOR_ROTATION_PITCH_270:
        return None
    t = to_local(msg.time_boot_ms * 1e-3)
    if t is None:
        return None
    lo, hi, d = msg.min_distance * 0.01, msg.max_distance * 0.01, msg.current_distance * 0.01
    # ArduPilot reports max + 1 cm, PX4 UINT16_MAX or 0 when nothing is in range.
    dist = d if (lo <= d <= hi and msg.current_distance not in (0, 65535)) else None
    return RangeSample(t_s=t, distance_m=dist, min_m=lo, max_m=hi)


def landed_state_from_extended_sys_state(msg: MAVLinkMessage, t_rx_s: float) -> LandedStateSample | None:
    """EXTENDED_SYS_STATE -> LandedStateSample stamped with its arrival (the message has no time);
    a value outside MAV_LANDED_STATE is refused (None), not guessed."""
    ls = int(getattr(msg, "landed_state", -1))
    if not 0 <= ls <= 4:
        return None
    return LandedStateSample(t_s=float(t_rx_s), landed_state=ls)


# --------------------------------------------------------------------------- commands out

# SET_ATTITUDE_TARGET type_mask bits (common.xml ATTITUDE_TARGET_TYPEMASK).
_IGN_ROLL_RATE = 1
_IGN_PITCH_RATE = 2
_IGN_YAW_RATE = 4
_IGN_THRUST = 64
_IGN_ATTITUDE = 128


def setpoint_R_e_q(sp: Setpoint, yaw_enu_rad: float) -> Rotation:
    """The commanded attitude: the core's own, or roll/pitch (3.1-3.2) about the current yaw."""
    if sp.R_e_q_target is not None:
        return sp.R_e_q_target
    # Q0 is E rotated by yaw; roll and pitch are applied in Q0 (intrinsic z-y-x, thesis 2.1).
    # rotation_from_euler_zyx = Rotation.from_euler("ZYX", ...) to 1e-15, at half its cost (every setpoint).
    return rotation_from_euler_zyx(yaw_enu_rad, sp.pitch_rad, sp.roll_rad)


def ardupilot_climb_thrust(climb_rate_mps: float, max_climb_mps: float, max_descent_mps: float) -> float:
    """ArduPilot's default reading of thrust as climb rate: 0.5 = hold, 1 = max up, 0 = max down."""
    c = float(climb_rate_mps)
    if not math.isfinite(c):
        return 0.5
    if c >= 0:
        return 0.5 + 0.5 * min(c / max_climb_mps, 1.0)
    return 0.5 - 0.5 * min(-c / max_descent_mps, 1.0)


def set_attitude_target(
    sp: Setpoint,
    *,
    time_boot_ms: int,
    target_system: int,
    target_component: int,
    yaw_enu_rad: float,
    thrust_mode: str = "thrust",  # "thrust" (PX4, ArduPilot with GUID_OPTIONS bit 3) or "climb_rate"
    max_climb_mps: float = 2.5,
    max_descent_mps: float = 1.5,
) -> MAVLinkMessage:
    """Setpoint -> SET_ATTITUDE_TARGET (quaternion FRD->NED, yaw rate FRD, thrust).

    Roll / pitch rates are left to the autopilot's attitude loop; the yaw
    rate is sent only when non-zero (otherwise the quaternion's yaw holds).
    Non-finite inputs give a level, hover-ish command rather than NaN on the wire.
    """
    try:
        q = R_e_q_to_mavlink_quat(setpoint_R_e_q(sp, yaw_enu_rad))
    except ValueError:  # NaN angles make scipy refuse the quaternion
        q = [math.nan] * 4
    if not _finite(*q):
        q = R_e_q_to_mavlink_quat(Rotation.from_euler("z", yaw_enu_rad if _finite(yaw_enu_rad) else 0.0))
    mask = _IGN_ROLL_RATE | _IGN_PITCH_RATE
    yaw_rate_frd = -float(sp.yaw_rate_radps) if _finite(sp.yaw_rate_radps) else 0.0
    if yaw_rate_frd == 0.0:
        mask |= _IGN_YAW_RATE
    if thrust_mode == "climb_rate":
        thrust = ardupilot_climb_thrust(sp.climb_rate_mps, max_climb_mps, max_descent_mps)
    else:
        thrust = float(sp.thrust_norm) if _finite(sp.thrust_norm) else 0.0
    thrust = min(max(thrust, 0.0), 1.0)
    return mavlink.MAVLink_set_attitude_target_message(
        time_boot_ms=int(time_boot_ms) & 0xFFFFFFFF,
        target_system=target_system,
        target_component=target_component,
        type_mask=mask,
        q=q,
        body_roll_rate=0.0,
        body_pitch_rate=0.0,
        body_yaw_rate=yaw_rate_frd,
        thrust=thrust,
    )
