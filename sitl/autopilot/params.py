"""Autopilot parameters: one frozen dataclass tree, loaded from config/autopilot/<flavour>.yaml.

Names in comments are the real autopilots' parameters each field stands for,
so a user who knows PX4 / ArduPilot can map them (COM_OF_LOSS_T, GUID_TIMEOUT ...).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from config.loader import load_config, param, resolve

from .precland_params import PlndParams, Px4PrecLandParams

Flavour = Literal["px4", "ardupilot"]


@dataclass(frozen=True)
class OffboardParams:
    """PX4 offboard rules (also used for ArduPilot's GUIDED attitude input)."""

    min_rate_hz: float = param(2.0, min=0.1, max=100.0, unit="Hz",
                               doc="setpoints must stream at least this fast to count (PX4: > 2 Hz)")
    loss_timeout_s: float = param(1.0, min=0.05, max=60.0, unit="s", doc="COM_OF_LOSS_T")
    failsafe: Literal["hold", "land"] = param("hold", doc="COM_OBL_RC_ACT: what setpoint loss does")
    quat_norm_tol: float = param(1e-2, min=1e-6, max=0.5, doc="|‖q‖-1| above this rejects a setpoint")


@dataclass(frozen=True)
class GuidedParams:
    """ArduPilot GUIDED / GUIDED_NOGPS attitude-target rules."""

    options: int = param(0, min=0, max=65535, doc="GUID_OPTIONS; bit 3 (8) = thrust as thrust")
    timeout_s: float = param(3.0, min=0.1, max=30.0, unit="s", doc="GUID_TIMEOUT")
    speed_up_mps: float = param(2.5, min=0.1, max=10.0, unit="m/s", doc="WPNAV_SPEED_UP: thrust 1.0")
    speed_down_mps: float = param(1.5, min=0.1, max=10.0, unit="m/s", doc="WPNAV_SPEED_DN: thrust 0.0")


@dataclass(frozen=True)
class HoldParams:
    """Cascaded position -> velocity -> acceleration controller of the hold / land / takeoff modes."""

    pos_kp: float = param(0.95, min=0.0, max=10.0, unit="1/s", doc="MPC_XY_P")
    vel_kp: float = param(1.8, min=0.0, max=20.0, unit="1/s", doc="MPC_XY_VEL_P_ACC")
    vel_ki: float = param(0.4, min=0.0, max=20.0, unit="1/s^2", doc="MPC_XY_VEL_I_ACC")
    z_kp: float = param(1.0, min=0.0, max=10.0, unit="1/s", doc="MPC_Z_P")
    z_vel_kp: float = param(4.0, min=0.0, max=30.0, unit="1/s", doc="MPC_Z_VEL_P_ACC")
    z_vel_ki: float = param(2.0, min=0.0, max=30.0, unit="1/s^2", doc="MPC_Z_VEL_I_ACC")
    max_speed_xy_mps: float = param(5.0, min=0.1, max=30.0, unit="m/s", doc="MPC_XY_VEL_MAX")
    max_climb_mps: float = param(3.0, min=0.1, max=10.0, unit="m/s", doc="MPC_Z_VEL_MAX_UP")
    max_descent_mps: float = param(1.5, min=0.1, max=10.0, unit="m/s", doc="MPC_Z_VEL_MAX_DN")
    max_tilt_deg: float = param(35.0, min=1.0, max=80.0, unit="deg", doc="MPC_TILTMAX_AIR")
    max_accel_xy_mps2: float = param(4.0, min=0.1, max=20.0, unit="m/s^2")
    brake_time_s: float = param(0.5, min=0.0, max=5.0, unit="s",
                                doc="hold captures position + v * this (stop where it can brake)")


@dataclass(frozen=True)
class LandParams:
    speed_mps: float = param(0.7, min=0.1, max=5.0, unit="m/s", doc="MPC_LAND_SPEED / LAND_SPEED")
    detect_time_s: float = param(1.0, min=0.05, max=10.0, unit="s", doc="land detector hysteresis")
    detect_vz_mps: float = param(0.5, min=0.01, max=2.0, unit="m/s",
                                 doc="landed if |vz estimate| below this ...")
    detect_thrust_frac: float = param(0.5, min=0.0, max=1.0,
                                      doc="... and thrust below this fraction of hover thrust")
    disarm_after_land_s: float = param(2.0, min=0.0, max=60.0, unit="s", doc="COM_DISARM_LAND")
    disarm_preflight_s: float = param(10.0, min=0.0, max=600.0, unit="s",
                                      doc="COM_DISARM_PRFLT / DISARM_DELAY: armed but never took off")
    idle_thrust: float = param(0.05, min=0.0, max=0.3, doc="armed on the ground")


@dataclass(frozen=True)
class TakeoffParams:
    default_alt_m: float = param(2.5, min=0.5, max=100.0, unit="m", doc="MIS_TAKEOFF_ALT (NaN in the command)")
    climb_mps: float = param(1.5, min=0.1, max=10.0, unit="m/s", doc="MPC_TKO_SPEED")
    reached_m: float = param(0.3, min=0.05, max=5.0, unit="m", doc="takeoff done within this of the target")


@dataclass(frozen=True)
class NavParams:
    """The autopilot's own estimator: GPS-velocity-aided complementary attitude filter + fixed-gain GPS/baro fusion."""

    att_kp: float = param(0.3, min=0.0, max=10.0, unit="1/s", doc="accelerometer tilt correction gain")
    att_ki: float = param(0.02, min=0.0, max=5.0, unit="1/s^2", doc="gyro bias integral gain")
    mag_kp: float = param(0.2, min=0.0, max=10.0, unit="1/s", doc="magnetometer yaw correction gain")
    accel_gate_frac: float = param(0.15, min=0.0, max=1.0,
                                   doc="fallback levelling (no GPS velocity) skipped while |f| differs from g by more than this fraction")
    att_vel_kp: float = param(0.7, min=0.0, max=50.0, unit="1/s^2",
                              doc="GPS-velocity-aided tilt correction gain (0 = accelerometer levelling only)")
    att_vel_kv: float = param(2.2, min=0.1, max=50.0, unit="1/s",
                              doc="velocity innovation gain of the tilt observer's own velocity")
    att_vel_ki: float = param(0.1, min=0.0, max=10.0, unit="1/s",
                              doc="gyro bias learning from the GPS-aided tilt correction")
    att_vel_max_rate_radps: float = param(0.2, min=0.0, max=5.0, unit="rad/s",
                                          doc="cap on the GPS-aided tilt correction rate")
    heading_sigma0_rad: float = param(0.2, min=0.0, max=3.2, unit="rad",
                                      doc="tilt observer's own heading offset (never reported: the reported yaw "
                                          "stays the magnetometer's): prior std, also its ceiling; 0 = off")
    heading_q_rad2ps: float = param(1e-5, min=0.0, max=1.0, unit="rad^2/s",
                                    doc="its variance growth (magnetometer bias drift, yaw-loop wander)")
    heading_max_rad: float = param(0.6, min=0.0, max=3.2, unit="rad", doc="cap on that heading offset")
    tilt_sigma_rad: float = param(0.005, min=1e-5, max=0.5, unit="rad",
                                  doc="tilt uncertainty the heading update assumes (shares the innovation)")
    vel_aid_noise_mps: float = param(0.15, min=0.001, max=10.0, unit="m/s",
                                     doc="GPS velocity noise the heading update assumes")
    gps_delay_s: float = param(0.0, min=0.0, max=1.0, unit="s",
                               doc="EKF2_GPS_DELAY / EK3_GPS_DELAY: GPS velocity is fused against the attitude "
                                   "observer's state this long ago (set it to the receiver's latency)")
    vel_aid_timeout_s: float = param(0.6, min=0.05, max=10.0, unit="s",
                                     doc="no GPS velocity this long -> accelerometer levelling, observer restarts")
    vel_aid_gate_mps: float = param(3.0, min=0.1, max=100.0, unit="m/s",
                                    doc="GPS velocity innovation above this does not steer the tilt (glitch)")
    gps_pos_gain: float = param(0.25, min=0.0, max=1.0, doc="per-fix position innovation gain")
    gps_vel_gain: float = param(0.4, min=0.0, max=1.0, doc="per-fix velocity innovation gain")
    gps_pos_to_vel_gain: float = param(0.1, min=0.0, max=5.0, unit="1/s", doc="position innovation into velocity")
    baro_gain: float = param(0.05, min=0.0, max=1.0, doc="per-sample baro altitude innovation gain")
    baro_to_vz_gain: float = param(0.05, min=0.0, max=5.0, unit="1/s", doc="baro innovation into vz")
    gps_vz_gain: float = param(0.3, min=0.0, max=1.0, doc="per-fix GPS vertical velocity gain")
    gps_gate_m: float = param(5.0, min=0.5, max=1000.0, unit="m",
                              doc="horizontal GPS innovation gate (EKF2_GPS_P_GATE-like): larger is not fused")
    gps_reset_s: float = param(5.0, min=0.1, max=120.0, unit="s",
                               doc="GPS rejected this long -> position reset to GPS (EKF2 reset on timeout)")


@dataclass(frozen=True)
class StreamRates:
    """Default MAVLink stream rates (Hz; 0 = off). MAV_CMD_SET_MESSAGE_INTERVAL changes them at run time."""

    HEARTBEAT: float = param(1.0, min=0.0, max=1000.0, unit="Hz")
    SYS_STATUS: float = param(1.0, min=0.0, max=1000.0, unit="Hz")
    EXTENDED_SYS_STATE: float = param(2.0, min=0.0, max=1000.0, unit="Hz")
    HIGHRES_IMU: float = param(50.0, min=0.0, max=1000.0, unit="Hz")
    ATTITUDE: float = param(50.0, min=0.0, max=1000.0, unit="Hz")
    ATTITUDE_QUATERNION: float = param(50.0, min=0.0, max=1000.0, unit="Hz")
    GLOBAL_POSITION_INT: float = param(10.0, min=0.0, max=1000.0, unit="Hz")
    GPS_RAW_INT: float = param(5.0, min=0.0, max=1000.0, unit="Hz")
    LOCAL_POSITION_NED: float = param(30.0, min=0.0, max=1000.0, unit="Hz")
    SCALED_PRESSURE: float = param(10.0, min=0.0, max=1000.0, unit="Hz")
    ALTITUDE: float = param(10.0, min=0.0, max=1000.0, unit="Hz")
    DISTANCE_SENSOR: float = param(20.0, min=0.0, max=1000.0, unit="Hz")
    HOME_POSITION: float = param(0.5, min=0.0, max=1000.0, unit="Hz")
    TIMESYNC: float = param(1.0, min=0.0, max=1000.0, unit="Hz", doc="own TIMESYNC requests, as PX4")


@dataclass(frozen=True)
class AutopilotParams:
    flavour: Flavour = param("px4")
    control_rate_hz: float = param(100.0, min=10.0, max=1000.0, unit="Hz",
                                   doc="position / mode loop; Autopilot.step splits dt to at most 1/this")
    offboard: OffboardParams = field(default_factory=OffboardParams)
    guided: GuidedParams = field(default_factory=GuidedParams)
    hold: HoldParams = field(default_factory=HoldParams)
    land: LandParams = field(default_factory=LandParams)
    takeoff: TakeoffParams = field(default_factory=TakeoffParams)
    nav: NavParams = field(default_factory=NavParams)
    streams: StreamRates = field(default_factory=StreamRates)
    precland: Px4PrecLandParams = field(default_factory=Px4PrecLandParams)  # PX4 PLD_* / LTEST_*
    plnd: PlndParams = field(default_factory=PlndParams)                     # ArduPilot PLND_*


def load_autopilot_params(name_or_path: str | Path) -> AutopilotParams:
    """``px4`` / ``ardupilot`` (shipped files) or a path to a YAML file."""
    return load_config(resolve(name_or_path, "autopilot"), AutopilotParams)


def default_params(flavour: Flavour) -> AutopilotParams:
    """The shipped config for a flavour (falls back to built-in defaults if the file is missing)."""
    path = resolve(flavour, "autopilot")
    if path.exists():
        p = load_config(path, AutopilotParams)
        if p.flavour != flavour:
            raise ValueError(f"{path}: flavour is {p.flavour!r}, expected {flavour!r}")
        return p
    return AutopilotParams(flavour=flavour)
