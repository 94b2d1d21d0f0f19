"""PX4: OFFBOARD mode.

PX4 accepts OFFBOARD only while setpoints already stream (>= 2 Hz), so the
adapter streams first (``warmup_s``) and only then sends MAV_CMD_DO_SET_MODE
with the custom main mode 6.  Thrust is normalized collective 0..1.  Hold is
AUTO.LOITER.  custom_mode = sub_mode << 24 | main_mode << 16 (px4_custom_mode.h).
"""

from __future__ import annotations

from ..mavlink_codec import MAVLinkMessage, mavlink
from .base import Adapter

MAIN_MANUAL, MAIN_ALTCTL, MAIN_POSCTL, MAIN_AUTO, MAIN_ACRO, MAIN_OFFBOARD, MAIN_STABILIZED = 1, 2, 3, 4, 5, 6, 7
SUB_AUTO = {1: "READY", 2: "TAKEOFF", 3: "LOITER", 4: "MISSION", 5: "RTL", 6: "LAND", 8: "FOLLOW_TARGET", 9: "PRECLAND"}
_MAIN_NAMES = {1: "MANUAL", 2: "ALTCTL", 3: "POSCTL", 4: "AUTO", 5: "ACRO", 6: "OFFBOARD", 7: "STABILIZED", 8: "RATTITUDE"}


def px4_custom_mode(main: int, sub: int = 0) -> int:
    return (sub << 24) | (main << 16)


OFFBOARD = px4_custom_mode(MAIN_OFFBOARD)  # 393216
AUTO_LOITER = px4_custom_mode(MAIN_AUTO, 3)  # 50593792
AUTO_LAND = px4_custom_mode(MAIN_AUTO, 6)  # 100925440


class PX4Adapter(Adapter):
    flavour = "px4"
    thrust_mode = "thrust"

    @property
    def offboard_mode(self) -> int:
        return OFFBOARD

    @property
    def hold_mode(self) -> int:
        return AUTO_LOITER

    @property
    def land_mode(self) -> int:
        return AUTO_LAND

    def mode_name(self, custom_mode: int | None) -> str:
        if custom_mode is None:
            return "unknown"
        main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
        name = _MAIN_NAMES.get(main, f"main{main}")
        if main == MAIN_AUTO:
            name += "." + SUB_AUTO.get(sub, f"sub{sub}")
        return name

    def set_mode_command(self, custom_mode: int) -> MAVLinkMessage:
        main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
        return self._command_long(
            mavlink.MAV_CMD_DO_SET_MODE, float(mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(main), float(sub)
        )
