"""The adapter state machine shared by PX4 and ArduPilot.

The daemon streams SET_ATTITUDE_TARGET while :attr:`Adapter.commanding`; the
adapter decides when to ask the autopilot for its offboard-style mode, checks
the HEARTBEAT confirms it, and notices when the mode changes away (the pilot
took over): then it stops commanding at once and never fights the pilot by
asking for the mode again.

::

    IDLE --engage--> ENGAGING --heartbeat shows our mode--> ENGAGED
                        |  denied / timeout                    | heartbeat shows another mode
                        v                                      v
                      FAILED                                 LOST
    any --release--> IDLE (optionally asking for the autopilot's hold mode)
"""

from __future__ import annotations

import logging
from enum import Enum
from typing import Callable

from ..mavlink_codec import MAVLinkMessage, mavlink

log = logging.getLogger("precland.adapter")

Send = Callable[[MAVLinkMessage], bool]


HOLD_FOLLOW_UP_S = 10.0  # how long a hand-back's hold request is re-sent while unanswered

class AdapterState(str, Enum):
    IDLE = "IDLE"
    ENGAGING = "ENGAGING"
    ENGAGED = "ENGAGED"
    LOST = "LOST"
    FAILED = "FAILED"


def flavour_from_heartbeat(msg: MAVLinkMessage) -> str | None:
    if msg.autopilot == mavlink.MAV_AUTOPILOT_PX4:
        return "px4"
    if msg.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA:
        return "ardupilot"
    return None


_RESULT_NAMES = {v: k for k, v in vars(mavlink).items() if k.startswith("MAV_RESULT_") and isinstance(v, int)}


def result_name(result: int) -> str:
    return _RESULT_NAMES.get(int(result), str(result)).replace("MAV_RESULT_", "")


class Adapter:
    """Base: mode handshake and mode-change detection.  Subclasses give modes and thrust reading."""

    flavour = "base"
    thrust_mode = "thrust"  # "thrust" or "climb_rate" (how SET_ATTITUDE_TARGET.thrust is read)

    def __init__(
        self,
        send: Send,
        *,
        target_system: int = 1,
        target_component: int = 1,
        warmup_s: float = 0.5,
        retry_s: float = 1.0,
        mode_timeout_s: float = 4.0,
    ) -> None:
        self.send = send
        self.target_system = target_system
        self.target_component = target_component
        self.warmup_s = warmup_s
        self.retry_s = retry_s
        self.mode_timeout_s = mode_timeout_s
        self.state = AdapterState.IDLE
        self.reason = ""
        self.custom_mode: int | None = None
        self.armed = False
        self.t_last_heartbeat: float | None = None
        self._t_engage = 0.0
        self._t_last_request: float | None = None
        self.t_lost: float | None = None
        self.mode_requests = 0
        # hand-back follow-up: the hold request is re-sent until the autopilot shows a mode other
        # than ours (a request lost on a dead link must not leave it in offboard with no setpoints)
        self._hold_until_s: float | None = None
        self._hold_sent_s = 0.0
        self.hold_resends = 0

    # ----------------------------------------------------------- subclass API
    @property
    def offboard_mode(self) -> int:
        raise NotImplementedError

    @property
    def hold_mode(self) -> int:
        raise NotImplementedError

    @property
    def land_mode(self) -> int:
        raise NotImplementedError

    def mode_name(self, custom_mode: int | None) -> str:
        return str(custom_mode)

    def set_mode_command(self, custom_mode: int) -> MAVLinkMessage:
        raise NotImplementedError

    def prepare(self, t_s: float) -> None:
        """Called once the autopilot is seen (ArduPilot sets GUID_OPTIONS here)."""

    def ready(self) -> tuple[bool, str]:
        """Whether a landing may start as far as this autopilot is concerned."""
        return True, ""

    def on_param_value(self, msg: MAVLinkMessage, t_s: float) -> None:
        pass

    @property
    def lean_limit_deg(self) -> float | None:
        """The lean angle the autopilot clips our attitude setpoints to, when it does and we know it
        (ArduPilot: ANGLE_MAX).  None = no such clip known (PX4 offboard attitude is not tilt-limited)."""
        return None

    # ------------------------------------------------------------- inputs
    def on_heartbeat(self, msg: MAVLinkMessage, t_s: float) -> str | None:
        """Update mode / armed.  Returns a reason if we just lost control (pilot took over)."""
        self.t_last_heartbeat = t_s
        self.custom_mode = int(msg.custom_mode)
        self.armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        if self.state == AdapterState.ENGAGING and self.custom_mode == self.offboard_mode:
            self.state = AdapterState.ENGAGED
            self.reason = f"autopilot in {self.mode_name(self.custom_mode)}"
            log.info("engaged: %s", self.reason)
        elif self.state == AdapterState.ENGAGED and self.custom_mode != self.offboard_mode:
            self.state = AdapterState.LOST
            self.t_lost = t_s
            name = self.mode_name(self.custom_mode)
            # RTL / LAND are what an autopilot's failsafe (RC or data-link loss, battery) switches to:
            # say so, the operator must not look for a pilot who did nothing
            who = "the autopilot has control (failsafe or pilot)" if ("RTL" in name or "LAND" in name) else "pilot has control"
            self.reason = f"mode changed to {name}: {who}"
            log.warning("lost control: %s", self.reason)
            return self.reason
        return None

    def on_command_ack(self, msg: MAVLinkMessage, t_s: float) -> None:
        if msg.command != mavlink.MAV_CMD_DO_SET_MODE or self.state != AdapterState.ENGAGING:
            return
        if msg.result in (mavlink.MAV_RESULT_ACCEPTED, mavlink.MAV_RESULT_IN_PROGRESS):
            return  # wait for the heartbeat to show the mode
        self.state = AdapterState.FAILED
        self.reason = f"autopilot refused {self.mode_name(self.offboard_mode)} ({result_name(msg.result)})"
        log.warning("engage failed: %s", self.reason)

    # ------------------------------------------------------------- actions
    @property
    def commanding(self) -> bool:
        """Stream setpoints now?  (Before the mode switch too: PX4 demands a stream first.)"""
        return self.state in (AdapterState.ENGAGING, AdapterState.ENGAGED)

    def engage(self, t_s: float) -> None:
        self.state = AdapterState.ENGAGING
        self.reason = "streaming setpoints before the mode switch"
        self._t_engage = t_s
        self._t_last_request = None
        self.t_lost = None

    def tick(self, t_s: float) -> None:
        """Once per control period: the mode request and its retries / timeout."""
        if self.state != AdapterState.ENGAGING:
            return
        if t_s - self._t_engage > self.warmup_s + self.mode_timeout_s:
            self.state = AdapterState.FAILED
            self.reason = f"autopilot did not enter {self.mode_name(self.offboard_mode)} within {self.mode_timeout_s:.0f} s"
            return
        if t_s - self._t_engage < self.warmup_s:
            return
        if self._t_last_request is None or t_s - self._t_last_request >= self.retry_s:
            self._t_last_request = t_s
            self.mode_requests += 1
            self.send(self.set_mode_command(self.offboard_mode))

    def release(self, t_s: float, *, to_hold: bool) -> None:
        """Stop commanding; ask for the autopilot's hold mode unless the pilot already has it."""
        was = self.state
        self.state = AdapterState.IDLE
        if to_hold and was in (AdapterState.ENGAGING, AdapterState.ENGAGED, AdapterState.FAILED):
            self.send(self.set_mode_command(self.hold_mode))
            self.reason = f"handed back in {self.mode_name(self.hold_mode)}"
            self._hold_until_s, self._hold_sent_s = t_s + HOLD_FOLLOW_UP_S, t_s
        else:
            self.reason = "idle"

    def hand_back_orphan(self, t_s: float) -> None:
        """The autopilot is in our offboard mode but we are not landing (a companion restarted
        after it died mid-landing: nobody streams setpoints any more).  Ask for the hold mode,
        with the hand-back's follow-up; never a setpoint, never our offboard mode."""
        if self.state != AdapterState.IDLE:
            return
        self.send(self.set_mode_command(self.hold_mode))
        self.reason = f"handed back in {self.mode_name(self.hold_mode)}"
        self._hold_until_s, self._hold_sent_s = t_s + HOLD_FOLLOW_UP_S, t_s

    def follow_up(self, t_s: float) -> None:
        """After a hand-back to hold: re-send the hold request every ``retry_s`` while the heartbeat
        still shows our offboard mode, for ``HOLD_FOLLOW_UP_S``.  Stops as soon as the autopilot
        shows any other mode (hold, or one the pilot / a failsafe chose: never fought) or a new
        landing engages."""
        if self._hold_until_s is None:
            return
        if self.state != AdapterState.IDLE or self.custom_mode != self.offboard_mode or t_s > self._hold_until_s:
            if t_s > self._hold_until_s and self.custom_mode == self.offboard_mode:
                log.warning("autopilot still in %s %.0f s after the hand-back", self.mode_name(self.custom_mode),
                            HOLD_FOLLOW_UP_S)
            self._hold_until_s = None
            return
        if t_s - self._hold_sent_s >= self.retry_s:
            self._hold_sent_s = t_s
            self.hold_resends += 1
            self.send(self.set_mode_command(self.hold_mode))

    def _command_long(self, command: int, *params: float) -> MAVLinkMessage:
        p = list(params) + [0.0] * (7 - len(params))
        return mavlink.MAVLink_command_long_message(self.target_system, self.target_component, command, 0, *p)
