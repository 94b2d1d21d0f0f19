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
refuses to start one (``lean_limit_deg``).

GUID_TIMEOUT is how long Copter keeps flying the last attitude target and thrust after the
stream stops, before it levels with climb rate 0.  If this process dies mid-descent that last
thrust is often below hover (a descent being started): held for ArduPilot's default 3 s it
drops the vehicle at ~3 m/s (the sitl fault case ``companion_sigkill``).  With
``max_guid_timeout_s`` the adapter reads GUID_TIMEOUT and, if longer, lowers it with PARAM_SET
(as PX4's COM_OF_LOSS_T defaults to 1 s); it is ready once a PARAM_VALUE shows the new value,
and after its tries it goes on with a warning that names the risk.  Copter mode numbers: STABILIZE 0, GUIDED 4, LOITER 5, RTL 6, LAND 9,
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
GUID_TIMEOUT = "GUID_TIMEOUT"  # s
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

    def due(self, t_s: float, *, answering: bool = False) -> bool:
        """Whether to send now (the send is counted); False while waiting and after giving up.
        ``answering``: in reply to a PARAM_VALUE, so no wait for ``retry_s`` -- but still counted,
        so an autopilot that keeps answering with the old value cannot start an endless exchange."""
        waiting = not answering and self.t_last_s is not None and t_s - self.t_last_s < self.retry_s
        if self.gave_up or waiting:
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

    def __init__(self, send: Send, *, use_thrust: bool = True, max_guid_timeout_s: float | None = None,
                 param_retry_s: float = 1.0, param_tries: int = 5, **kw) -> None:
        super().__init__(send, **kw)
        self.use_thrust = use_thrust
        self.max_guid_timeout_s = max_guid_timeout_s
        self.guid_timeout_s: float | None = None  # as last read from the autopilot
        self._timeout_req = _ParamRetry(
            param_retry_s, param_tries,
            "GUID_TIMEOUT not confirmed at or below the configured maximum after %d tries: if this companion "
            "dies mid-landing the autopilot flies its last setpoint for GUID_TIMEOUT (ArduPilot default 3 s)")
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
        """Read ANGLE_MAX, GUID_OPTIONS (then set bit 3) and GUID_TIMEOUT (then lower it); retried
        from :meth:`tick_params`."""
        self._prepare_angle_max(t_s)
        self._prepare_thrust(t_s)
        self._prepare_guid_timeout(t_s)

    @property
    def guid_timeout_ok(self) -> bool:
        """GUID_TIMEOUT read and at or below ``max_guid_timeout_s`` (or no maximum configured)."""
        if self.max_guid_timeout_s is None:
            return True
        # float32 on the wire: 1.0 comes back as 1.0, 0.3 as 0.30000001
        return self.guid_timeout_s is not None and self.guid_timeout_s <= self.max_guid_timeout_s + 1e-4

    def _prepare_guid_timeout(self, t_s: float) -> None:
        if self.guid_timeout_ok or not self._timeout_req.due(t_s):
            return
        if self.guid_timeout_s is None:
            self.send(mavlink.MAVLink_param_request_read_message(self.target_system, self.target_component, GUID_TIMEOUT.encode(), -1))
        else:
            self._send_guid_timeout()

    def _send_guid_timeout(self) -> None:
        assert self.max_guid_timeout_s is not None
        self.send(
            mavlink.MAVLink_param_set_message(
                self.target_system, self.target_component, GUID_TIMEOUT.encode(), float(self.max_guid_timeout_s),
                mavlink.MAV_PARAM_TYPE_REAL32,
            )
        )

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
        if pid == GUID_TIMEOUT:
            self._on_guid_timeout(float(msg.param_value), t_s)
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

    def _on_guid_timeout(self, value_s: float, t_s: float) -> None:
        if not math.isfinite(value_s) or value_s < 0.0:
            log.warning("ignoring GUID_TIMEOUT = %r from the autopilot", value_s)
            return
        was_ok = self.guid_timeout_ok
        if self.guid_timeout_s is None:
            # the reads' tries are spent finding the value: the sets get their own (a reply that
            # came after the reads gave up still gets its PARAM_SET)
            r = self._timeout_req
            self._timeout_req = _ParamRetry(r.retry_s, r.tries, r.give_up_msg)
        self.guid_timeout_s = value_s
        if self.max_guid_timeout_s is None:
            return
        if self.guid_timeout_ok:
            if not was_ok:
                log.info("GUID_TIMEOUT = %.2f s: a lost setpoint stream is levelled after that long", value_s)
        elif self._timeout_req.due(t_s, answering=True):
            log.info("GUID_TIMEOUT = %.2f s > %.2f s (ardupilot.max_guid_timeout_s): lowering it",
                     value_s, self.max_guid_timeout_s)
            self._send_guid_timeout()

    def ready(self) -> tuple[bool, str]:
        if self.angle_max_deg is None and not self._angle_req.gave_up:
            return False, "ANGLE_MAX not yet read from the autopilot"
        if self.use_thrust and not self.thrust_verified and not self._thrust_req.gave_up:
            return False, "GUID_OPTIONS bit 3 not yet confirmed by the autopilot"
        if not self.guid_timeout_ok and not self._timeout_req.gave_up:
            return False, (f"GUID_TIMEOUT not yet confirmed at or below {self.max_guid_timeout_s:g} s "
                           "(ardupilot.max_guid_timeout_s)")
        return True, ""
