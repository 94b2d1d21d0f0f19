"""Flight modes of the two flavours: names, MAVLink numbers, and what each one does.

PX4 packs its mode in HEARTBEAT.custom_mode as ``main_mode << 16 | sub_mode << 24``
(px4_custom_mode.h); ArduPilot Copter sends its mode number as is.  Internally
each mode maps to one :class:`Behaviour`, the thing the controller actually does.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum, IntEnum


class Behaviour(str, Enum):
    HOLD = "hold"              # hold position + altitude on the autopilot's own estimate
    LAND = "land"              # straight down at the land speed, disarm on touchdown
    TAKEOFF = "takeoff"        # climb to the takeoff altitude, then hold
    OFFBOARD = "offboard"      # PX4 OFFBOARD: external attitude + thrust setpoints
    GUIDED = "guided"          # ArduPilot GUIDED: hold; attitude targets accepted
    GUIDED_NOGPS = "guided_nogps"  # ArduPilot: attitude targets; none -> level, climb rate 0
    RTL = "rtl"                # fly to home at the current altitude, then land
    PRECLAND = "precland"      # PX4 AUTO.PRECLAND: navigator/precland.cpp (sitl/autopilot/precland.py)
    UNSUPPORTED = "unsupported"  # a real mode number this simulator does not fly


class MavResult(IntEnum):
    """MAV_RESULT values (COMMAND_ACK.result)."""

    ACCEPTED = 0
    TEMPORARILY_REJECTED = 1
    DENIED = 2
    UNSUPPORTED = 3
    FAILED = 4
    IN_PROGRESS = 5


@dataclass(frozen=True)
class Ack:
    """Answer to a command or mode request; truthy when accepted."""

    result: MavResult
    text: str = ""

    def __bool__(self) -> bool:
        return self.result == MavResult.ACCEPTED


@dataclass(frozen=True)
class ModeDef:
    name: str            # as the flavour's GCS shows it
    number: int          # PX4 custom_mode, or ArduPilot Copter mode number
    behaviour: Behaviour


def px4_custom_mode(main: int, sub: int = 0) -> int:
    return (main << 16) | (sub << 24)


def px4_decode(custom_mode: int) -> tuple[int, int]:
    return (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF


# PX4 main modes: MANUAL 1, ALTCTL 2, POSCTL 3, AUTO 4, ACRO 5, OFFBOARD 6, STABILIZED 7.
# AUTO sub modes: READY 1, TAKEOFF 2, LOITER 3, MISSION 4, RTL 5, LAND 6, ..., PRECLAND 9.
PX4_MODES: tuple[ModeDef, ...] = (
    ModeDef("MANUAL", px4_custom_mode(1), Behaviour.UNSUPPORTED),
    ModeDef("ALTCTL", px4_custom_mode(2), Behaviour.UNSUPPORTED),
    ModeDef("POSCTL", px4_custom_mode(3), Behaviour.HOLD),  # sticks centred (no RC): holds
    ModeDef("AUTO.TAKEOFF", px4_custom_mode(4, 2), Behaviour.TAKEOFF),
    ModeDef("AUTO.LOITER", px4_custom_mode(4, 3), Behaviour.HOLD),
    ModeDef("AUTO.MISSION", px4_custom_mode(4, 4), Behaviour.UNSUPPORTED),
    ModeDef("AUTO.RTL", px4_custom_mode(4, 5), Behaviour.RTL),
    ModeDef("AUTO.LAND", px4_custom_mode(4, 6), Behaviour.LAND),
    # precland.cpp's state machine on LANDING_TARGET (sitl/autopilot/precland.py); without a
    # target it searches, then falls back to a normal landing, as PX4 does.
    ModeDef("AUTO.PRECLAND", px4_custom_mode(4, 9), Behaviour.PRECLAND),
    ModeDef("ACRO", px4_custom_mode(5), Behaviour.UNSUPPORTED),
    ModeDef("OFFBOARD", px4_custom_mode(6), Behaviour.OFFBOARD),
    ModeDef("STABILIZED", px4_custom_mode(7), Behaviour.UNSUPPORTED),
)

ARDUPILOT_MODES: tuple[ModeDef, ...] = (
    ModeDef("STABILIZE", 0, Behaviour.UNSUPPORTED),  # needs RC throttle: not simulated
    ModeDef("ACRO", 1, Behaviour.UNSUPPORTED),
    ModeDef("ALT_HOLD", 2, Behaviour.UNSUPPORTED),
    ModeDef("AUTO", 3, Behaviour.UNSUPPORTED),
    ModeDef("GUIDED", 4, Behaviour.GUIDED),
    ModeDef("LOITER", 5, Behaviour.HOLD),
    ModeDef("RTL", 6, Behaviour.RTL),
    ModeDef("LAND", 9, Behaviour.LAND),
    ModeDef("POSHOLD", 16, Behaviour.HOLD),
    ModeDef("BRAKE", 17, Behaviour.HOLD),
    ModeDef("GUIDED_NOGPS", 20, Behaviour.GUIDED_NOGPS),
)

# Short names a pilot types on sitl's console (and tests use), per flavour.
_ALIASES: dict[str, dict[str, str]] = {
    "px4": {
        "hold": "AUTO.LOITER", "loiter": "AUTO.LOITER", "land": "AUTO.LAND",
        "precland": "AUTO.PRECLAND", "takeoff": "AUTO.TAKEOFF", "offboard": "OFFBOARD",
        "posctl": "POSCTL", "position": "POSCTL", "rtl": "AUTO.RTL", "mission": "AUTO.MISSION",
        "manual": "MANUAL", "altctl": "ALTCTL", "stabilized": "STABILIZED", "acro": "ACRO",
    },
    "ardupilot": {
        "hold": "LOITER", "loiter": "LOITER", "land": "LAND", "offboard": "GUIDED_NOGPS",
        "guided": "GUIDED", "guided_nogps": "GUIDED_NOGPS", "rtl": "RTL", "poshold": "POSHOLD",
        "brake": "BRAKE", "stabilize": "STABILIZE", "alt_hold": "ALT_HOLD", "auto": "AUTO",
        "acro": "ACRO",
    },
}


def modes_of(flavour: str) -> tuple[ModeDef, ...]:
    if flavour == "px4":
        return PX4_MODES
    if flavour == "ardupilot":
        return ARDUPILOT_MODES
    raise ValueError(f"unknown autopilot flavour {flavour!r} (expected 'px4' or 'ardupilot')")


def find_mode(flavour: str, name: str) -> ModeDef | None:
    """A mode by its flavour name (``AUTO.LOITER``) or alias (``loiter``), case-insensitive."""
    key = name.strip()
    alias = _ALIASES[flavour].get(key.lower())
    if alias is not None:
        key = alias
    for m in modes_of(flavour):
        if m.name.upper() == key.upper():
            return m
    return None


def mode_by_number(flavour: str, number: int) -> ModeDef | None:
    """PX4: the full custom_mode (sub mode 0 of AUTO is not a mode); ArduPilot: the mode number."""
    for m in modes_of(flavour):
        if m.number == number:
            return m
    if flavour == "px4":
        main, sub = px4_decode(number)
        # Some GCSs send main mode AUTO with sub 0 or only the main mode in custom_mode.
        for m in modes_of(flavour):
            if px4_decode(m.number) == (main, sub):
                return m
    return None


def hold_mode(flavour: str) -> ModeDef:
    m = find_mode(flavour, "hold")
    assert m is not None
    return m


def land_mode(flavour: str) -> ModeDef:
    m = find_mode(flavour, "land")
    assert m is not None
    return m
