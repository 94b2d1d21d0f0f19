"""Measurement and command types handed to (and answered by) the landing core.

These are the only inputs the sans-IO core ever sees.  Both drivers build
them: the daemon from MAVLink messages and camera frames, the lockstep
harness from the simulator's sensor outputs.  Neither passes ground truth.

Conventions (DESIGN.md, thesis 2.1):
- times are float seconds on the companion's monotonic clock;
- inertial frame E is east-north-up, body frame Q is x forward, y left, z up;
- body-planar frame Q0 is E rotated by the vehicle's yaw (origin at the vehicle);
- camera frame C is OpenCV's: x right, y down, z along the optical axis;
- pad (marker) frame M: x forward, y left, z up (right-handed);
- ``R_a_b`` is a :class:`scipy.spatial.transform.Rotation` that rotates
  vectors expressed in frame b into frame a (thesis ``R_b^a``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum

import numpy as np
from scipy.spatial.transform import Rotation


@dataclass(frozen=True, eq=False)
class AttitudeSample:
    """Autopilot attitude estimate (ATTITUDE_QUATERNION), in ENU / FLU."""

    t_s: float
    R_e_q: Rotation
    rates_q_radps: np.ndarray  # (3,) body rates p, q, r about FLU axes


@dataclass(frozen=True, eq=False)
class ImuSample:
    """Specific force and body rates (HIGHRES_IMU), FLU axes (thesis 2.19, 2.20)."""

    t_s: float
    accel_q_mps2: np.ndarray  # (3,) specific force; ~[0, 0, +g] at rest
    gyro_q_radps: np.ndarray  # (3,)


@dataclass(frozen=True, eq=False)
class VehicleNavSample:
    """Autopilot's GPS-aided position / velocity estimate in local ENU about home.

    Carries the GPS bias of the vehicle (thesis 2.23): fine for rendezvous,
    useless for the last metre.
    """

    t_s: float
    p_e_m: np.ndarray  # (3,)
    v_e_mps: np.ndarray  # (3,)


@dataclass(frozen=True, eq=False)
class TargetGpsSample:
    """The target vehicle's own GPS report (GLOBAL_POSITION_INT / FOLLOW_TARGET), local ENU."""

    t_s: float
    p_e_m: np.ndarray  # (3,)
    v_e_mps: np.ndarray | None = None  # (3,) when the target reports it


@dataclass(frozen=True)
class BaroSample:
    """Barometric altitude above home (thesis 2.24): biased, drifting."""

    t_s: float
    alt_m: float


@dataclass(frozen=True)
class RangeSample:
    """Downward rangefinder / sonar (thesis 2.25): unbiased but faulty; ``None`` = no echo."""

    t_s: float
    distance_m: float | None
    min_m: float = 0.2
    max_m: float = 7.0


#: MAV_LANDED_STATE values (MAVLink common.xml), so the core needs no MAVLink import.
LANDED_UNDEFINED, LANDED_ON_GROUND, LANDED_IN_AIR, LANDED_TAKEOFF, LANDED_LANDING = 0, 1, 2, 3, 4


@dataclass(frozen=True)
class LandedStateSample:
    """The autopilot's own land detector (EXTENDED_SYS_STATE.landed_state, a MAV_LANDED_STATE value).

    The message carries no timestamp: ``t_s`` is its arrival on the companion's clock.
    """

    t_s: float
    landed_state: int


@dataclass(frozen=True, eq=False)
class PadObservation:
    """One camera frame's pad measurement, attitude-compensated (thesis 2.26).

    ``p_rel_q0_m`` is P_r: the pad centre relative to the vehicle's centre of
    gravity, in Q0.  ``t_capture_s`` is the exposure instant, not the
    arrival time: filters must fuse it there (delayed fusion).
    """

    t_capture_s: float
    p_rel_q0_m: np.ndarray  # (3,)
    cov_q0_m2: np.ndarray  # (3, 3)
    R_q0_m: Rotation  # pad orientation in Q0 (yaw / roll / pitch of the deck)
    n_tags: int = 1
    frame_id: int = 0


@dataclass(frozen=True)
class FrameMiss:
    """A processed camera frame in which the pad was not found (for loss timing)."""

    t_capture_s: float
    frame_id: int = 0


class Phase(str, Enum):
    IDLE = "IDLE"
    RENDEZVOUS = "RENDEZVOUS"
    ACQUISITION = "ACQUISITION"
    TRACKING = "TRACKING"
    DESCENT = "DESCENT"
    FINAL = "FINAL"
    LANDED = "LANDED"
    ABORT = "ABORT"


@dataclass(frozen=True, eq=False)
class Setpoint:
    """What the core asks of the autopilot: attitude + normalized thrust.

    ``R_e_q_target`` is the full commanded attitude (roll, pitch from the
    inversion 3.1-3.2; yaw held).  ``thrust_norm`` is 0..1 collective thrust
    for PX4 / ArduPilot (GUID_OPTIONS bit 3); ``climb_rate_mps`` is the
    same intent for ArduPilot's default thrust-as-climb-rate reading.
    ``active`` False means "do not command": hand control back.
    """

    t_s: float
    roll_rad: float
    pitch_rad: float
    yaw_rate_radps: float
    thrust_norm: float
    phase: Phase
    reason: str = ""
    R_e_q_target: Rotation | None = None
    climb_rate_mps: float = 0.0
    active: bool = True
    debug: dict[str, float] = field(default_factory=dict)
