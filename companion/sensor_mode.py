"""Sensor mode of the daemon (``mode: sensor``): precland as the vision sensor of the autopilot's own precland.

Every processed frame with the pad in it becomes one LANDING_TARGET to the autopilot, at camera
rate, in the form that autopilot consumes (:mod:`companion.landing_target`; the firmware
behind each form is cited there and in docs/sensor-mode.md).  The landing core still runs, fed
as in pilot mode, but only as the sensor: its attitude history compensates the frame
(thesis 2.26) and the tracker's window follows its prediction.  It is never asked for a
setpoint.  In sensor mode the companion sends no SET_ATTITUDE_TARGET, no mode change, no
arming and no parameter: the GCS or the pilot starts the autopilot's own landing (PX4:
AUTO.PRECLAND / MAV_CMD_NAV_LAND param2 = 2; ArduPilot: LAND with PLND_ENABLED = 1,
PLND_TYPE = 1), and a land command sent to the companion is refused with that advice.

``time_usec``: PX4 maps it with its own TIMESYNC offset to the sender (``Timesync::sync_stamp``:
``usec + offset``, the offset measured from our answers to its TIMESYNC requests), so for PX4 it
is the capture time on *our* clock; ArduPilot only compares successive stamps
(``correct_offboard_timestamp_usec_to_ms``), so it gets the capture time on the autopilot's
clock through our TIMESYNC estimate.

PX4's default form, ``position_valid`` + MAV_FRAME_LOCAL_NED, needs the vehicle's position in
PX4's local frame at the capture instant: LOCAL_POSITION_NED is requested (30 Hz) and kept
for a few seconds here.
"""

from __future__ import annotations

import bisect
import logging
from dataclasses import dataclass
from typing import Any, Callable, Literal

import numpy as np

from config.loader import param

from . import landing_target as lt
from .mavlink_codec import MAVLinkMessage

log = logging.getLogger("precland.sensor")

SENSOR_LOCAL_POSITION_HZ = 30.0


@dataclass(frozen=True)
class SensorConfig:
    """``sensor:`` in the companion config (used only with ``mode: sensor``)."""

    px4_form: Literal["local_ned", "angles"] = param(
        "local_ned", doc="PX4: position_valid + MAV_FRAME_LOCAL_NED (landing_target_pose directly), or angles "
                         "(irlock_report -> landing_target_estimator, needs a rangefinder)")
    px4_ltest_sens_rot: int = param(2, min=0, max=7, doc="the autopilot's LTEST_SENS_ROT (angles form; stock 2 = yaw 90)")
    attitude: Literal["latest", "capture"] = param(
        "latest", doc="body axes of the ray: the newest attitude (what the autopilot rotates it with) or the capture one")


@dataclass
class SensorStats:
    sent: int = 0
    not_below: int = 0
    no_attitude: int = 0
    no_position: int = 0
    no_timesync: int = 0


class LandingTargetSender:
    """Observation -> LANDING_TARGET for the connected flavour; no state but a short position history."""

    def __init__(self, cfg: SensorConfig, send: Callable[[MAVLinkMessage], None],
                 to_remote: Callable[[float], float | None]) -> None:
        self.cfg = cfg
        self.send = send
        self.to_remote = to_remote
        self.stats = SensorStats()
        self._R_latest: Any = None
        self._pos_t: list[float] = []
        self._pos_ned: list[np.ndarray] = []

    def on_attitude(self, sample: Any) -> None:
        if sample is not None:
            self._R_latest = sample.R_e_q

    def on_local_position(self, t_local_s: float, p_ned_m: np.ndarray) -> None:
        if self._pos_t and t_local_s <= self._pos_t[-1]:
            return
        self._pos_t.append(t_local_s)
        self._pos_ned.append(np.asarray(p_ned_m, dtype=float))
        if len(self._pos_t) > 300:
            del self._pos_t[:150], self._pos_ned[:150]

    def _pos_at(self, t: float) -> np.ndarray | None:
        ts = self._pos_t
        if not ts or t < ts[0] or t > ts[-1] + 0.5:
            return None
        i = bisect.bisect_left(ts, t)
        if i >= len(ts):
            return self._pos_ned[-1]
        if i == 0:
            return self._pos_ned[0]
        a = (t - ts[i - 1]) / max(ts[i] - ts[i - 1], 1e-9)
        return self._pos_ned[i - 1] + a * (self._pos_ned[i] - self._pos_ned[i - 1])

    def build(self, flavour: str, obs: Any, R_capture: Any) -> lt.LandingTarget | None:
        """The LANDING_TARGET for one PadObservation (None, counted, when it cannot be sent)."""
        st = self.stats
        if R_capture is None:
            st.no_attitude += 1
            return None
        R_apply = self._R_latest if (self.cfg.attitude == "latest" and self._R_latest is not None) else R_capture
        t_cap = float(obs.t_capture_s)
        if flavour == "px4":
            t_us = int(round(t_cap * 1e6))  # our clock: PX4's sync_stamp adds its offset to us
            if self.cfg.px4_form == "angles":
                m = lt.px4_irlock_angles(obs.p_rel_q0_m, R_capture, t_us, R_e_q_apply=R_apply,
                                         sens_rot=self.cfg.px4_ltest_sens_rot)
            else:
                p = self._pos_at(t_cap)
                if p is None:
                    st.no_position += 1
                    return None
                m = lt.px4_local_ned(obs.p_rel_q0_m, R_capture, p, t_us, R_q0_m=getattr(obs, "R_q0_m", None))
        else:
            remote = self.to_remote(t_cap)
            if remote is None:
                st.no_timesync += 1
                return None
            m = lt.ardupilot_body_frd(obs.p_rel_q0_m, R_capture, int(round(remote * 1e6)), R_e_q_apply=R_apply,
                                      R_q0_m=getattr(obs, "R_q0_m", None))
        if m is None:
            st.not_below += 1
        return m

    def on_observation(self, flavour: str | None, obs: Any, R_capture: Any) -> bool:
        """Send the LANDING_TARGET for a PadObservation (a FrameMiss sends nothing)."""
        if flavour is None or type(obs).__name__ != "PadObservation":
            return False
        m = self.build(flavour, obs, R_capture)
        if m is None:
            return False
        self.send(lt.to_message(m))
        self.stats.sent += 1
        return True


SENSOR_MODE_DENIED = ("sensor mode: start the autopilot's own precision landing "
                      "(PX4 AUTO.PRECLAND / NAV_LAND param2=2 to the autopilot; ArduPilot LAND with PLND)")


class SensorSide:
    """The daemon's sensor-mode glue (a base of :class:`companion.daemon.Daemon`, before the session)."""

    sensor: LandingTargetSender | None = None

    def _init_sensor(self) -> None:
        cfg = self.cfg  # type: ignore[attr-defined]
        if cfg.mode != "sensor":
            self.sensor = None
            return
        self.sensor = LandingTargetSender(cfg.sensor, self.send, self.timesync.to_remote)  # type: ignore[attr-defined]
        log.info("sensor mode: LANDING_TARGET per frame; no setpoints, no mode changes (PX4 form %s)", cfg.sensor.px4_form)

    def _on_detection(self, result: Any) -> None:
        super()._on_detection(result)  # type: ignore[misc]  # the core is fed as in pilot mode
        if self.sensor is None or self.core is None:  # type: ignore[attr-defined]
            return
        with self.core_lock:  # type: ignore[attr-defined]
            R = self.core.attitude_at(result.t_capture_s) if hasattr(result, "t_capture_s") else None  # type: ignore[attr-defined]
        self.sensor.on_observation(self.flavour, result, R)  # type: ignore[attr-defined]

    def _h_command_sensor(self, msg: MAVLinkMessage, t: float, from_ap: bool) -> None:
        from .mavlink_codec import mavlink
        from .session import MAV_CMD_USER_1, LandingSession

        if self.sensor is not None and msg.target_system == self.sysid and msg.target_component == self.compid \
                and int(msg.command) in (MAV_CMD_USER_1, mavlink.MAV_CMD_NAV_LAND):  # type: ignore[attr-defined]
            self.counters.commands += 1  # type: ignore[attr-defined]
            self._deny((msg.get_srcSystem(), msg.get_srcComponent()), int(msg.command), SENSOR_MODE_DENIED)  # type: ignore[attr-defined]
            return
        LandingSession._h_command(self, msg, t, from_ap)  # type: ignore[arg-type]

    def _h_attitude_sensor(self, msg: MAVLinkMessage, t: float, from_ap: bool) -> None:
        from . import telemetry as tm
        from .link import LinkSide

        LinkSide._h_attitude_q(self, msg, t, from_ap)  # type: ignore[arg-type]
        if self.sensor is not None and from_ap and self.timesync.converged:  # type: ignore[attr-defined]
            self.sensor.on_attitude(tm.attitude_from_quaternion(msg, self._to_local))  # type: ignore[attr-defined]

    def _h_local_position(self, msg: MAVLinkMessage, t: float, from_ap: bool) -> None:
        if self.sensor is None or not from_ap or not self.timesync.converged:  # type: ignore[attr-defined]
            return
        p = np.array([msg.x, msg.y, msg.z], dtype=float)
        tl = self._to_local(msg.time_boot_ms * 1e-3)  # type: ignore[attr-defined]
        if tl is not None and np.all(np.isfinite(p)):
            self.sensor.on_local_position(tl, p)


SENSOR_HANDLERS: dict[str, Callable[[Any, MAVLinkMessage, float, bool], None]] = {
    "COMMAND_LONG": SensorSide._h_command_sensor,
    "COMMAND_INT": SensorSide._h_command_sensor,
    "ATTITUDE_QUATERNION": SensorSide._h_attitude_sensor,
    "LOCAL_POSITION_NED": SensorSide._h_local_position,
}


def sensor_streams(cfg: Any) -> Any:
    """The companion config with LOCAL_POSITION_NED requested in sensor mode (PX4's LOCAL_NED form)."""
    from dataclasses import replace

    if cfg.mode != "sensor" or cfg.streams.local_position_ned_hz > 0:
        return cfg
    out = replace(cfg, streams=replace(cfg.streams, local_position_ned_hz=SENSOR_LOCAL_POSITION_HZ))
    if cfg.lander_inline is not None:
        object.__setattr__(out, "lander_inline", cfg.lander_inline)
    return out
