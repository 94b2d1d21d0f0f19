"""ArduPilot Copter: GUIDED_NOGPS with SET_ATTITUDE_TARGET.

ArduPilot reads SET_ATTITUDE_TARGET.thrust as a climb rate (0.5 = hold)
unless GUID_OPTIONS bit 3 ("SetAttitudeTarget interprets thrust as thrust")
is set.  With ``use_thrust`` the adapter reads GUID_OPTIONS, sets bit 3 with
PARAM_SET and only calls itself ready once a PARAM_VALUE shows the bit; if
that never happens it falls back to climb-rate thrust (and says so).  Hold is
LOITER.  It also reads ANGLE_MAX: Copter's GUIDED angle control scales
roll and pitch so that their combined lean stays within it
(ModeGuided::angle_control_run), so a landing planned for a steeper lean
would be flown by a different vehicle than the guidance models; the daemon
refuses to start one (``lean_limit_deg``).  Copter mode numbers: STABILIZE 0, GUIDED 4, LOITER 5, RTL 6, LAND 9,
GUIDED_NOGPS 20.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

from ..mavlink_codec import MAVLinkMessage, mavlink
from .base import Adapter, Send

log = logging.getLogger("precland.adapter")

COPTER_MODES = {0: "STABILIZE", 2: "ALT_HOLD", 3: "AUTO", 4: "GUIDED", 5: "LOITER", 6: "RTL", 9: "LAND", 16: "POSHOLD", 20: "GUIDED_NOGPS"}
GUIDED_NOGPS = 20
LOITER = 5
GUID_OPTIONS = "GUID_OPTIONS"
ANGLE_MAX = "ANGLE_MAX"  # centidegrees
BIT_THRUST = 1 << 3


@dataclass
class _ParamRetry:
    """The retry budget of one parameter exchange: at most ``tries`` sends, ``retry_s`` apart; then
    it gives up once, logging ``give_up_msg`` (with the number of tries)."""

    retry_s: float
    tries: int
    give_up_msg: str
    sent: int = 0
    t_last_s: float | None = None
    gave_up: bool = False

    def due(self, t_s: float) -> bool:
        """Whether to send now (the send is counted); False while waiting and after giving up."""
        if self.gave_up or (self.t_last_s is not None and t_s - self.t_last_s < self.retry_s):
            return False
        if self.sent >= self.tries:
            self.gave_up = True
            log.warning(self.give_up_msg, self.sent)
            return False
        self.t_last_s = t_s
        self.sent += 1
        return True


def _param_id(msg: MAVLinkMessage) -> str:
    pid = msg.param_id
    if isinstance(pid, bytes):
        pid = pid.decode("ascii", "replace")
    return pid.rstrip("\x00")


class ArduPilotAdapter(Adapter):
    flavour = "ardupilot"

    def __init__(self, send: Send, *, use_thrust: bool = True, param_retry_s: float = 1.0, param_tries: int = 5, **kw) -> None:
        super().__init__(send, **kw)
        self.use_thrust = use_thrust
        self.guid_options: int | None = None
        self.thrust_verified = False
        self._thrust_req = _ParamRetry(param_retry_s, param_tries,
                                       "GUID_OPTIONS bit 3 not confirmed after %d tries: thrust is sent as climb rate")
        self.angle_max_deg: float | None = None
        self._angle_req = _ParamRetry(param_retry_s, param_tries,
                                      "ANGLE_MAX not read after %d tries: the lander's lean limit is not checked against it")

    @property
    def lean_limit_deg(self) -> float | None:  # type: ignore[override]
        return self.angle_max_deg

    @property
    def thrust_mode(self) -> str:  # type: ignore[override]
        return "thrust" if self.thrust_verified else "climb_rate"

    @property
    def offboard_mode(self) -> int:
        return GUIDED_NOGPS

    @property
    def hold_mode(self) -> int:
        return LOITER

    @property
    def land_mode(self) -> int:
        return 9  # LAND

    def mode_name(self, custom_mode: int | None) -> str:
        if custom_mode is None:
            return "unknown"
        return COPTER_MODES.get(custom_mode, f"mode{custom_mode}")

    def set_mode_command(self, custom_mode: int) -> MAVLinkMessage:
        return self._command_long(
            mavlink.MAV_CMD_DO_SET_MODE, float(mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(custom_mode)
        )

    # --------------------------------------------------------- GUID_OPTIONS
    def prepare(self, t_s: float) -> None:
        """Read ANGLE_MAX, and GUID_OPTIONS (then set bit 3); retried from :meth:`tick_params`."""
        self._prepare_angle_max(t_s)
        self._prepare_thrust(t_s)

    def _prepare_angle_max(self, t_s: float) -> None:
        if self.angle_max_deg is not None or not self._angle_req.due(t_s):
            return
        self.send(mavlink.MAVLink_param_request_read_message(self.target_system, self.target_component, ANGLE_MAX.encode(), -1))

    def _prepare_thrust(self, t_s: float) -> None:
        if not self.use_thrust or self.thrust_verified or not self._thrust_req.due(t_s):
            return
        if self.guid_options is None:
            self.send(mavlink.MAVLink_param_request_read_message(self.target_system, self.target_component, GUID_OPTIONS.encode(), -1))
        else:
            self._send_set(self.guid_options | BIT_THRUST)

    tick_params = prepare

    def _send_set(self, value: int) -> None:
        self.send(
            mavlink.MAVLink_param_set_message(
                self.target_system, self.target_component, GUID_OPTIONS.encode(), float(value), mavlink.MAV_PARAM_TYPE_INT32
            )
        )

    def on_param_value(self, msg: MAVLinkMessage, t_s: float) -> None:
        pid = _param_id(msg)
        if pid == ANGLE_MAX:
            cd = float(msg.param_value)
            if math.isfinite(cd) and cd > 0:
                if self.angle_max_deg is None:
                    log.info("ANGLE_MAX = %.0f cdeg: GUIDED lean is clipped at %.1f deg", cd, cd / 100.0)
                self.angle_max_deg = cd / 100.0
            else:
                log.warning("ignoring ANGLE_MAX = %r from the autopilot", msg.param_value)
            return
        if pid != GUID_OPTIONS:
            return
        value = int(round(msg.param_value))
        self.guid_options = value
        if value & BIT_THRUST:
            if not self.thrust_verified:
                log.info("GUID_OPTIONS = %d: thrust is read as thrust", value)
            self.thrust_verified = True
        elif self.use_thrust and not self._thrust_req.gave_up:
            self._thrust_req.t_last_s = t_s
            self._send_set(value | BIT_THRUST)

    def ready(self) -> tuple[bool, str]:
        if self.angle_max_deg is None and not self._angle_req.gave_up:
            return False, "ANGLE_MAX not yet read from the autopilot"
        if self.use_thrust and not self.thrust_verified and not self._thrust_req.gave_up:
            return False, "GUID_OPTIONS bit 3 not yet confirmed by the autopilot"
        return True, ""
