"""Names a ground station prints for MAVLink numbers, from the specs, not from pymavlink's tables.

pymavlink's generated enums lag the MAVLink spec (2.4.50 has no ``MAV_RESULT_CANCELLED`` = 6,
which the companion sends after a GCS abort), and they know nothing of the autopilots' own
``HEARTBEAT.custom_mode`` encodings.  These tables are the project's fixed copy:

- ``MAV_RESULT``: common.xml (mavlink/mavlink, MAV_RESULT 0..9);
- PX4: ``custom_mode = sub_mode << 24 | main_mode << 16`` (PX4-Autopilot
  ``src/modules/commander/px4_custom_mode.h``: ``PX4_CUSTOM_MAIN_MODE``, ``PX4_CUSTOM_SUB_MODE_AUTO``,
  ``PX4_CUSTOM_SUB_MODE_POSCTL``);
- ArduPilot Copter: ``custom_mode`` is the mode number (ardupilotmega.xml ``COPTER_MODE``,
  ArduCopter ``mode.h``).

Pure functions, no I/O.
"""

from __future__ import annotations

MAV_RESULT: dict[int, str] = {
    0: "ACCEPTED",
    1: "TEMPORARILY_REJECTED",
    2: "DENIED",
    3: "UNSUPPORTED",
    4: "FAILED",
    5: "IN_PROGRESS",
    6: "CANCELLED",
    7: "COMMAND_LONG_ONLY",
    8: "COMMAND_INT_ONLY",
    9: "COMMAND_UNSUPPORTED_MAV_FRAME",
}

MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_AUTOPILOT_PX4 = 12

PX4_MAIN_MODES: dict[int, str] = {
    1: "MANUAL", 2: "ALTCTL", 3: "POSCTL", 4: "AUTO", 5: "ACRO", 6: "OFFBOARD", 7: "STABILIZED",
    8: "RATTITUDE", 9: "SIMPLE", 10: "TERMINATION",
}
PX4_AUTO_SUB_MODES: dict[int, str] = {
    1: "READY", 2: "TAKEOFF", 3: "LOITER", 4: "MISSION", 5: "RTL", 6: "LAND", 7: "RTGS",
    8: "FOLLOW_TARGET", 9: "PRECLAND", 10: "VTOL_TAKEOFF",
}
PX4_POSCTL_SUB_MODES: dict[int, str] = {0: "", 1: "ORBIT"}

COPTER_MODES: dict[int, str] = {
    0: "STABILIZE", 1: "ACRO", 2: "ALT_HOLD", 3: "AUTO", 4: "GUIDED", 5: "LOITER", 6: "RTL",
    7: "CIRCLE", 9: "LAND", 11: "DRIFT", 13: "SPORT", 14: "FLIP", 15: "AUTOTUNE", 16: "POSHOLD",
    17: "BRAKE", 18: "THROW", 19: "AVOID_ADSB", 20: "GUIDED_NOGPS", 21: "SMART_RTL", 22: "FLOWHOLD",
    23: "FOLLOW", 24: "ZIGZAG", 25: "SYSTEMID", 26: "AUTOROTATE", 27: "AUTO_RTL", 28: "TURTLE",
}


def result_name(result: int) -> str:
    """``MAV_RESULT`` value -> its spec name without the prefix (``6`` -> ``CANCELLED``)."""
    return MAV_RESULT.get(int(result), f"RESULT_{int(result)}")


def px4_mode_name(custom_mode: int) -> str:
    """PX4 ``custom_mode`` -> ``MAIN`` or ``MAIN.SUB`` (``50593792`` -> ``AUTO.LOITER``)."""
    cm = int(custom_mode) & 0xFFFFFFFF
    main, sub = (cm >> 16) & 0xFF, (cm >> 24) & 0xFF
    if main not in PX4_MAIN_MODES:
        return f"unknown (custom_mode {cm})"
    main_name = PX4_MAIN_MODES[main]
    if main == 4:
        return f"AUTO.{PX4_AUTO_SUB_MODES.get(sub, f'sub{sub}')}" if sub else "AUTO"
    if main == 3 and sub:
        return f"POSCTL.{PX4_POSCTL_SUB_MODES.get(sub, f'sub{sub}')}"
    return main_name


def copter_mode_name(custom_mode: int) -> str:
    """ArduPilot Copter ``custom_mode`` -> mode name (``20`` -> ``GUIDED_NOGPS``)."""
    return COPTER_MODES.get(int(custom_mode), f"unknown (custom_mode {int(custom_mode)})")


def mode_name(autopilot: int, custom_mode: int) -> str | None:
    """The flight-mode name for a HEARTBEAT's (``autopilot``, ``custom_mode``); None when the
    sender is no autopilot we know the encoding of (a GCS, the companion, a camera)."""
    if autopilot == MAV_AUTOPILOT_PX4:
        return px4_mode_name(custom_mode)
    if autopilot == MAV_AUTOPILOT_ARDUPILOTMEGA:
        return copter_mode_name(custom_mode)
    return None
