"""The simulated autopilot, sans IO: estimator, modes, rules, own flying (see core.py)."""

from .core import (
    LANDED_IN_AIR,
    LANDED_LANDING,
    LANDED_ON_GROUND,
    LANDED_TAKEOFF,
    AttitudeTarget,
    Autopilot,
    StatusEvent,
)
from .modes import Ack, Behaviour, MavResult, ModeDef, find_mode, mode_by_number, modes_of
from .nav import NavState
from .params import AutopilotParams, default_params, load_autopilot_params

__all__ = [
    "Ack", "AttitudeTarget", "Autopilot", "AutopilotParams", "Behaviour", "LANDED_IN_AIR",
    "LANDED_LANDING", "LANDED_ON_GROUND", "LANDED_TAKEOFF", "MavResult", "ModeDef", "NavState",
    "StatusEvent", "default_params", "find_mode", "load_autopilot_params", "mode_by_number", "modes_of",
]
