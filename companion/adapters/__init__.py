"""Autopilot adapters: how PX4 and ArduPilot are asked to take our attitude setpoints.

``make_adapter(flavour, ...)`` picks one; ``flavour_from_heartbeat`` reads the
HEARTBEAT's ``autopilot`` field.  Both share :class:`base.Adapter`'s state
machine (IDLE -> ENGAGING -> ENGAGED, and LOST when the mode changes away).
"""

from .base import Adapter, AdapterState, flavour_from_heartbeat
from .ardupilot import ArduPilotAdapter
from .px4 import PX4Adapter


def make_adapter(flavour: str, **kw) -> Adapter:
    if flavour == "px4":
        return PX4Adapter(**kw)
    if flavour == "ardupilot":
        return ArduPilotAdapter(**kw)
    raise ValueError(f"unknown autopilot flavour {flavour!r} (expected px4 or ardupilot)")


__all__ = ["Adapter", "AdapterState", "ArduPilotAdapter", "PX4Adapter", "flavour_from_heartbeat", "make_adapter"]
