"""The daemon's landing session: start, progress, abort, hand-back, and the control tick.

A landing is one conversation with the GCS and one run of the landing core
(``guidance.lander.Lander``, sans-IO: it is handed samples with their own times and asked for
setpoints; it never sees a socket).

Landing protocol towards the GCS (MAVLink's long-running command): GCS commands
(COMMAND_LONG / COMMAND_INT to component 191) MAV_CMD_NAV_LAND with param2 = 2 or
MAV_CMD_USER_1 start a landing, MAV_CMD_USER_2 aborts.  Checks fail -> COMMAND_ACK DENIED and
the reason in STATUSTEXT; checks pass -> IN_PROGRESS (progress 0) at once, IN_PROGRESS again when
the autopilot shows the offboard mode and at every phase change (progress from the phase), and a
final ACCEPTED on touchdown, CANCELLED after a GCS abort or FAILED (autopilot refused the mode,
pilot took over, stale inputs ...; reason in STATUSTEXT).  Abort -> ACCEPTED; the core climbs /
holds, then hands back to the autopilot's hold mode.  A mode change away from ours (the pilot
took over) stops the setpoint stream before the next control tick.

The control tick (``control_hz``, on absolute deadlines, driven by the daemon): while a landing
is active, stale-input checks, ``core.step(t)`` -> SET_ATTITUDE_TARGET through the autopilot
adapter, phase STATUSTEXT; live figures go out as NAMED_VALUE_FLOAT / DEBUG_VECT.

Messages go out through the link side (:mod:`companion.link`): ``send``, ``_cmd``,
``_heartbeat`` and its state (adapter, TIMESYNC, last arrivals).
"""

from __future__ import annotations

import logging
import math
import threading
from pathlib import Path
from typing import Any, Callable

from .adapters import AdapterState
from .config import CompanionConfig, record_dir_path
from .mavlink_codec import MAVLinkMessage, mavlink
from . import status_wire
from . import telemetry as tm
from .link import LinkSide

log = logging.getLogger("precland.daemon")

MAV_CMD_USER_1 = 31010
MAV_CMD_USER_2 = 31011
PRECISION_LAND_REQUIRED = 2  # PRECISION_LAND_MODE_REQUIRED, NAV_LAND param2
MAV_RESULT_CANCELLED = getattr(mavlink, "MAV_RESULT_CANCELLED", 6)  # common.xml; missing from older pymavlink

FOREIGN_WARN_S = 5.0  # a refused foreign system is announced at most this often

_PHASE_PROGRESS = {"IDLE": 0, "RENDEZVOUS": 10, "ACQUISITION": 40, "TRACKING": 60, "DESCENT": 75, "FINAL": 90, "LANDED": 100, "ABORT": 0}


def lean_limit_reason(limit_deg: float | None, core: Any) -> str:
    """Why the landing core's tilt limit does not fit the autopilot's lean clip ("" = it fits).

    The guidance plans with ``vehicle.max_tilt_deg`` (its envelope, the fail-fast feasibility and
    the drag feed-forward, guidance/envelope.py); an autopilot that clips the lean lower (ArduPilot's
    ANGLE_MAX) flies a weaker vehicle than the one planned for, silently."""
    if limit_deg is None or core is None:
        return ""
    want = float(core.cfg.vehicle.max_tilt_deg)
    if want <= limit_deg + 0.05:
        return ""
    return (f"lander vehicle.max_tilt_deg {want:.0f} deg exceeds the autopilot's lean limit {limit_deg:.0f} deg "
            f"(ANGLE_MAX): lower vehicle.max_tilt_deg or raise ANGLE_MAX")



def load_lander_cfg(cfg: CompanionConfig, source: str = "companion config") -> Any:
    """The LanderConfig named (or inlined) by the companion config; ConfigError if bad."""
    from config.loader import apply_extends, from_dict
    from guidance.params import LanderConfig, load_lander_config

    if cfg.lander_inline is not None:
        # lander: {extends: lander_tuned, vehicle: {...}}: only what differs
        data = apply_extends(cfg.lander_inline, Path.cwd(), source, key_prefix="lander.")
        return from_dict(LanderConfig, data, source=source, prefix="lander")
    return load_lander_config(cfg.lander)



def default_core_factory(cfg: CompanionConfig, flavour: str) -> Any:
    """The real landing core from guidance/ (imported late: the daemon starts without it in tests)."""
    from guidance.lander import Lander

    return Lander(load_lander_cfg(cfg), autopilot=flavour)  # type: ignore[arg-type]



class LandingSession(LinkSide):
    """Landing state and the control tick (a base of :class:`companion.daemon.Daemon`)."""

    def _init_session(self, core_factory: Callable[[CompanionConfig, str], Any]) -> None:
        self.core_factory = core_factory
        self.core_lock = threading.Lock()
        self.core: Any = None
        self.recorder: Any = None
        self.landing = False
        self.phase = "IDLE"
        # (sys, comp, command) of the land command: IN_PROGRESS while landing, final result at the end
        self._pending_ack: tuple[int, int, int] | None = None
        self._engaged_announced = False
        self._gcs_aborted = False
        self.last_statustext = ""
        self._status_text_s = -math.inf  # when the periodic "precland status: PHASE: reason" last went out
        self.t_last_setpoint_s: float | None = None
        self.t_stop_commanding_s: float | None = None
        self._tick_late_s = 0.0
        self._t_landed: float | None = None
        self._skipped_last = False
        self._core_created_s = 0.0
        self._core_flew = False
        self._thrust_mode_recorded: str | None = None
        self.landed_hold_s = 1.0
        self.prune_thread: threading.Thread | None = None  # the last record rotation (tests join it)
        self._foreign_warned: dict[int, float] = {}  # system id -> when its refusal was last announced

    def _ensure_core(self, t_s: float) -> None:
        """Create the landing core (and its flight record) once the flavour is known."""
        if self.core is not None or self.flavour is None:
            return
        core = self.core_factory(self.cfg, self.flavour)
        self._core_created_s = t_s
        self._core_flew = False
        record_dir = record_dir_path(self.cfg)
        if record_dir is not None:
            try:
                from .flight_record import FlightRecorder, RecordingLander
                from config.loader import to_dict

                self.recorder = FlightRecorder.create(
                    record_dir,
                    t_s=t_s,
                    autopilot=self.flavour,
                    lander_config=getattr(core, "cfg", None),
                    meta={"companion": to_dict(self.cfg)},
                )
                core = RecordingLander(core, self.recorder, clock=self.clock)
                log.info("flight record: %s", self.recorder.directory)
                self._prune_records(record_dir, self.recorder.directory)
            except Exception as err:  # noqa: BLE001 - no record is bad, not flying is worse
                log.warning("flight record disabled for this landing core: %s", err)
                self.recorder = None
        self.core = core

    def _prune_records(self, record_dir: Path, current: Path) -> None:
        """Delete the oldest records beyond record_max_mb / record_max_count, in a thread: deleting
        hundreds of MB from an SD card must not stall the control loop."""
        from .flight_record import prune_records

        self.prune_thread = threading.Thread(
            target=prune_records, args=(record_dir,), name="flight-record-prune", daemon=True,
            kwargs={"max_total_bytes": int(self.cfg.record_max_mb * 1e6), "max_count": self.cfg.record_max_count,
                    "keep": (current,)})
        self.prune_thread.start()

    def _new_core_after_landing(self, t_s: float) -> None:
        """A landing core (and its record) serves one landing; the next gets a fresh one.

        Also called every ``record_idle_s`` while idle, so a daemon idling for hours keeps
        neither an ever-growing record nor a core fed for hours; a record in which no
        landing was started is deleted then.
        """
        if self.recorder is not None:
            try:
                self.recorder.close(t_s, keep=self._core_flew)
            except Exception:  # noqa: BLE001
                log.exception("closing the flight record failed")
            self.recorder = None
        with self.core_lock:
            self.core = None
            self._ensure_core(t_s)

    def _h_command(self, msg: MAVLinkMessage, t: float, from_ap: bool) -> None:
        if msg.target_system != self.sysid or msg.target_component != self.compid:
            return  # broadcasts and commands for the autopilot are not ours to act on
        self.counters.commands += 1
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        cmd = int(msg.command)
        if src[0] not in self.cfg.identity.gcs_system_ids and src[0] != self.sysid:
            self._refuse_foreign(t, src, cmd)
            return
        if self.recorder is not None:
            self.recorder.event(t, "gcs_command", command=cmd, src=list(src), param2=float(msg.param2))
        if not all(math.isfinite(float(getattr(msg, f"param{i}", 0.0))) for i in (1, 2)):
            self._deny(src, cmd, "command with a NaN / infinite parameter")
            return
        if cmd == MAV_CMD_USER_1 or (cmd == mavlink.MAV_CMD_NAV_LAND and int(round(msg.param2)) == PRECISION_LAND_REQUIRED):
            self.start_landing(t, src, cmd)
        elif cmd == mavlink.MAV_CMD_NAV_LAND:
            self._deny(src, cmd, "NAV_LAND to the companion needs param2=2 (precision required)")
        elif cmd == MAV_CMD_USER_2:
            self.abort_landing(t, "GCS abort")
            self._ack(src, cmd, mavlink.MAV_RESULT_ACCEPTED)
        elif cmd == mavlink.MAV_CMD_REQUEST_MESSAGE and int(msg.param1) == mavlink.MAVLINK_MSG_ID_HEARTBEAT:
            self._ack(src, cmd, mavlink.MAV_RESULT_ACCEPTED)
            self._heartbeat()
        else:
            self._ack(src, cmd, mavlink.MAV_RESULT_UNSUPPORTED)

    def _refuse_foreign(self, t: float, src: tuple[int, int], cmd: int) -> None:
        """A command from a system that is not a configured GCS (identity.gcs_system_ids): DENIED and
        counted.  The warning (log, STATUSTEXT, record) goes out at most every FOREIGN_WARN_S per
        system, so a flood of them costs one ACK each and never the control loop its period."""
        self.counters.foreign_commands += 1
        self._ack(src, cmd, mavlink.MAV_RESULT_DENIED)
        last = self._foreign_warned.get(src[0])
        if last is not None and t - last < FOREIGN_WARN_S:
            return
        self._foreign_warned[src[0]] = t
        text = (f"precland denied: command {cmd} from system {src[0]}, not a GCS "
                f"({self.counters.foreign_commands} refused so far)")
        log.warning("%s", text)
        if self.recorder is not None:
            self.recorder.event(t, "foreign_command", command=cmd, src=list(src), refused=self.counters.foreign_commands)
        self.statustext(text, mavlink.MAV_SEVERITY_WARNING)

    def _ack(self, dst: tuple[int, int], command: int, result: int, progress: int = 0) -> None:
        # On every link: the command may have come over the direct GCS link or via the autopilot's router;
        # the ACK's target fields tell other GCSs it is not theirs.
        self.send(mavlink.MAVLink_command_ack_message(command, result, progress, 0, dst[0], dst[1]), gcs_too=True)

    def _deny(self, dst: tuple[int, int], command: int, reason: str) -> None:
        self.counters.denied += 1
        log.warning("landing denied: %s", reason)
        self.statustext(f"precland denied: {reason}", mavlink.MAV_SEVERITY_WARNING)
        self._ack(dst, command, mavlink.MAV_RESULT_DENIED)

    def statustext(self, text: str, severity: int = mavlink.MAV_SEVERITY_INFO, *, periodic: bool = False) -> None:
        """STATUSTEXT (50 chars a chunk; longer texts go out as MAVLink 2 chunks with one id).

        ``periodic``: the status tick's repeated "precland status: ..." line, kept out of the log,
        the flight record and ``last_statustext`` (it repeats what they already hold)."""
        if periodic:
            log.debug("statustext %s", text)
        else:
            self.last_statustext = text
            log.info("statustext %s", text)
        data = text.encode("utf-8", "replace")
        if self.recorder is not None and not periodic:
            self.recorder.event(self.clock(), "statustext", text=text, severity=severity)
        if len(data) <= 50:
            self.send(mavlink.MAVLink_statustext_message(severity, data, 0, 0), gcs_too=True)
            return
        self._st_id = (getattr(self, "_st_id", 0) % 65535) + 1
        chunks = [data[i : i + 50] for i in range(0, len(data), 50)]
        for i, c in enumerate(chunks):
            self.send(mavlink.MAVLink_statustext_message(severity, c, self._st_id, i), gcs_too=True)

    def start_reasons(self, t: float) -> str | None:
        """Why a landing cannot start now (None = it can); checked in this order."""
        ad = self.adapter
        if ad is None or self.ap_seen_s is None or t - self.ap_seen_s > self.cfg.stale.heartbeat_s:
            return "no autopilot heartbeat"
        if not ad.armed:
            return "not armed"
        if not self.timesync.converged:
            return "timesync not converged"
        if not self.camera_configured:
            return "no camera"
        if self.camera is None or not self.camera.frames_recent(t, 2.0):
            err = getattr(self.camera, "source_error", "") if self.camera is not None else ""
            return f"no camera frames{f' ({err})' if err else ''}"
        ok, why = ad.ready()
        if not ok:
            return why
        lean = lean_limit_reason(ad.lean_limit_deg, self.core)
        if lean:
            return lean
        if self.georef is None:
            return "no home position / GPS fix"
        for kind, limit in (("attitude", self.cfg.stale.attitude_s), ("nav", self.cfg.stale.nav_s)):
            tl = self.last_rx.get(kind)
            if tl is None or t - tl > limit:
                return f"no {kind} stream"
        tl = self.last_rx.get("target")
        if tl is None or t - tl > self.cfg.stale.target_gps_s:
            return "no target GPS"
        if self.core is None:
            return "landing core not ready"
        with self.core_lock:
            ok, why = self.core.can_start(t)
        if not ok:
            return why or "landing core refused"
        return None

    def start_landing(self, t: float, src: tuple[int, int], cmd: int) -> None:
        if self.landing:
            self._ack(src, cmd, mavlink.MAV_RESULT_IN_PROGRESS, _PHASE_PROGRESS.get(self.phase, 0))
            return
        why = self.start_reasons(t)
        if why is not None:
            self._deny(src, cmd, why)
            return
        with self.core_lock:
            ok, why2 = self.core.start(t)
        if not ok:
            self._deny(src, cmd, why2 or "landing core refused")
            return
        assert self.adapter is not None
        self._core_flew = True
        self.adapter.engage(t)
        self._record_thrust_mode(t)
        self.landing = True
        self._pending_ack = (src[0], src[1], cmd)
        self._ack(src, cmd, mavlink.MAV_RESULT_IN_PROGRESS, 0)
        self.statustext("precland: landing started", mavlink.MAV_SEVERITY_NOTICE)
        log.info("landing started (command %d from %s)", cmd, src)

    def _progress(self) -> None:
        """COMMAND_ACK IN_PROGRESS for the land command, progress from the phase (a GCS shows a bar)."""
        if self._pending_ack is not None:
            s, c, cmd = self._pending_ack
            self._ack((s, c), cmd, mavlink.MAV_RESULT_IN_PROGRESS, _PHASE_PROGRESS.get(self.phase, 0))

    def _record_thrust_mode(self, t: float) -> None:
        """The record says how SET_ATTITUDE_TARGET.thrust is meant (replay compares the wire thrust)."""
        mode = self.adapter.thrust_mode if self.adapter is not None else None
        if mode != getattr(self, "_thrust_mode_recorded", None) and self.recorder is not None:
            self.recorder.event(t, "thrust_mode", mode=mode)
        set_flown = getattr(self.core, "set_thrust_flown", None) if mode is not None else None
        if set_flown is not None:
            # climb-rate thrust: the core's thrust command is not what flies (no impact evidence);
            # replay sets the same from this event.  A core without the method (a test's fake) is
            # left as it is: this must never fail the land command it runs in.
            set_flown(mode != "climb_rate")
        self._thrust_mode_recorded = mode

    def abort_landing(self, t: float, reason: str) -> None:
        """GCS abort: the core climbs / holds at a safe height, then hands back."""
        if not self.landing:
            self.statustext("precland: abort: no landing in progress")
            return
        with self.core_lock:
            self.core.abort(t, reason)
        self._gcs_aborted = True
        self.statustext(f"precland: abort ({reason})", mavlink.MAV_SEVERITY_WARNING)
        log.warning("abort: %s", reason)

    def _end_landing(self, t: float, reason: str, *, to_hold: bool, severity: int = mavlink.MAV_SEVERITY_NOTICE,
                     landed: bool = False) -> None:
        """Stop commanding now; hand the vehicle to the autopilot's hold mode if asked.

        The land command gets its final COMMAND_ACK: ACCEPTED on touchdown, CANCELLED after a
        GCS abort, FAILED otherwise (the reason is in the STATUSTEXT sent with it).
        """
        self.landing = False
        self._t_landed = None
        self.t_stop_commanding_s = t
        if self.adapter is not None:
            self.adapter.release(t, to_hold=to_hold)
        if self._pending_ack is not None:
            s, c, cmd = self._pending_ack
            result = (mavlink.MAV_RESULT_ACCEPTED if landed else
                      MAV_RESULT_CANCELLED if self._gcs_aborted else mavlink.MAV_RESULT_FAILED)
            self._ack((s, c), cmd, result, 100 if landed else 0)
            self._pending_ack = None
        self._engaged_announced = False
        self._gcs_aborted = False
        if self.recorder is not None:
            # on disk before anyone is told: a script (scripts/faults.py) or an operator that stops
            # the daemon on "landing ended" must find the record complete (it was written after the
            # log line and flushed up to 0.5 s later; a stop in between left it without its end)
            self.recorder.event(t, "landing_end", reason=reason)
            self.recorder.flush()
        self.statustext(f"precland: {reason}", severity)
        log.info("landing ended: %s", reason)
        self._new_core_after_landing(t)
        self._thrust_mode_recorded = None
        self.phase = "IDLE"

    def _autopilot_rebooted(self, t: float, text: str) -> None:
        """The link side saw the autopilot's clock restart: end a landing (hand back to hold: a
        rebooted autopilot is not in our mode, the request is only a follow-up); say it when idle."""
        if not self.landing:
            self.statustext(text, mavlink.MAV_SEVERITY_WARNING)
            return
        reason = "autopilot rebooted (time_boot_ms restarted): autopilot hold"
        with self.core_lock:
            self.core.abort(t, reason)
        self._end_landing(t, reason, to_hold=True, severity=mavlink.MAV_SEVERITY_CRITICAL)

    def _pilot_took_over(self, t: float, reason: str) -> None:
        if not self.landing:
            return
        with self.core_lock:
            self.core.abort(t, reason)
        self._end_landing(t, reason, to_hold=False, severity=mavlink.MAV_SEVERITY_WARNING)

    def control_tick(self, t: float) -> None:
        """One control period: stale checks, core step, setpoint out, watchdog."""
        late = max(0.0, self._tick_late_s)
        period = 1.0 / self.cfg.control_hz
        if late > 0.5 * period:
            self.counters.late_ticks += 1
        self.counters.max_tick_late_ms = max(self.counters.max_tick_late_ms, late * 1e3)
        healthy = late < 2.0 * period
        if self.landing and late > 2.0 * period and not self._skipped_last:
            # The process was stalled (not scheduled): datagrams that arrived meanwhile are still
            # queued (asyncio reads one per loop pass), so the core would step on a stale picture.
            # Skip this one tick and let the loop drain its input first; never two in a row.
            self._skipped_last = True
            self.counters.skipped_ticks += 1
        elif self.landing:
            self._skipped_last = False
            healthy &= self._landing_tick(t)
        if self.watchdog is not None:
            self.watchdog.feed(t, healthy)
        self._healthy = healthy

    def _landing_tick(self, t: float) -> bool:
        ad = self.adapter
        assert ad is not None
        for kind, limit in (("attitude", self.cfg.stale.attitude_s), ("nav", self.cfg.stale.nav_s)):
            tl = self.last_rx.get(kind)
            if tl is None or t - tl > limit:
                reason = f"{kind} stale ({(t - tl) if tl else math.inf:.2f} s): autopilot hold"
                with self.core_lock:
                    self.core.abort(t, reason)
                self._end_landing(t, reason, to_hold=True, severity=mavlink.MAV_SEVERITY_CRITICAL)
                return False
        if not ad.armed and ad.state == AdapterState.ENGAGED:
            if self.phase in ("FINAL", "LANDED"):  # the autopilot's land detector disarmed on touchdown
                self._end_landing(t, "landed (autopilot disarmed)", to_hold=False, landed=True)
            else:
                with self.core_lock:
                    self.core.abort(t, "vehicle disarmed")
                self._end_landing(t, "vehicle disarmed by the autopilot", to_hold=False, severity=mavlink.MAV_SEVERITY_CRITICAL)
            return True
        ad.tick(t)
        if ad.state == AdapterState.FAILED:
            with self.core_lock:
                self.core.abort(t, ad.reason)
            self._end_landing(t, ad.reason, to_hold=True, severity=mavlink.MAV_SEVERITY_ERROR)
            return True
        if ad.state == AdapterState.ENGAGED and not self._engaged_announced:
            self._engaged_announced = True
            self._progress()
            self.statustext(f"precland: {ad.reason}")
        if not ad.commanding:
            return True
        if ad.thrust_mode != self._thrust_mode_recorded:
            self._record_thrust_mode(t)
        with self.core_lock:
            sp = self.core.step(t)
        phase = getattr(sp.phase, "value", str(sp.phase))
        if phase != self.phase:
            self.statustext(f"precland: {phase}{f' - {sp.reason}' if sp.reason else ''}")
            self.phase = phase
            if self._engaged_announced:
                self._progress()
        if phase == "LANDED":
            # Touched down: motors idle for a moment (the core says thrust 0), then disarm and let go.
            if self._t_landed is None:
                self._t_landed = t
            if t - self._t_landed >= self.landed_hold_s or not ad.armed:
                self.send(self._cmd(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0.0))
                self._end_landing(t, f"landed{f' ({sp.reason})' if sp.reason else ''}", to_hold=False, landed=True)
                return True
        if not sp.active:
            self._end_landing(t, f"handed back: {sp.reason or phase}", to_hold=True)
            return True
        remote = self.timesync.to_remote(t)
        msg = tm.set_attitude_target(
            sp,
            time_boot_ms=int((remote if remote is not None else t) * 1e3),
            target_system=self.ap_sys,
            target_component=self.ap_comp,
            yaw_enu_rad=self.yaw_enu_rad,
            thrust_mode=ad.thrust_mode,
            max_climb_mps=self.cfg.ardupilot.max_climb_mps,
            max_descent_mps=self.cfg.ardupilot.max_descent_mps,
        )
        self.send(msg)
        self.counters.setpoints += 1
        self.t_last_setpoint_s = t
        return True

    def _debug_tick(self, t: float) -> None:
        """Live status for a GCS (companion/status_wire.py): the fixed NAMED_VALUE_FLOAT set, DEBUG_VECT
        PL_REL, and every few seconds "precland status: PHASE: reason". ``status_hz`` while landing, ~1 Hz idle."""
        if not self.landing and int(t * self.cfg.status_hz) % max(1, int(self.cfg.status_hz)) != 0:
            return
        if t - self._status_text_s >= status_wire.STATUS_TEXT_PERIOD_S:
            self._status_text_s = t
            self.statustext(status_wire.status_text(self.phase, self._phase_reason(t)), mavlink.MAV_SEVERITY_DEBUG,
                            periodic=True)
        if self.core is None:
            return
        try:
            with self.core_lock:
                status = dict(self.core.status())
        except Exception:  # noqa: BLE001
            return
        ms = int(((self.timesync.to_remote(t) or t) * 1e3)) & 0xFFFFFFFF
        for msg in status_wire.encode(status, self.phase if self.landing else "IDLE", ms, int(t * 1e6)):
            self.send(msg, gcs_too=True)

    def _phase_reason(self, t: float) -> str:
        """Why we are in the current phase (the core's last transition), or idle: why a landing
        cannot start now / "ready to land"."""
        if not self.landing:
            try:
                return self.start_reasons(t) or "ready to land"
            except Exception:  # noqa: BLE001 - a status line must never break the status tick
                return ""
        try:
            with self.core_lock:
                tr = list(getattr(self.core, "transitions", None) or [])
        except Exception:  # noqa: BLE001
            return ""
        return str(tr[-1][3]) if tr else ""

    def _on_detection(self, result: Any) -> None:
        core = self.core
        if core is None:
            return
        with self.core_lock:
            core.on_frame_detections(result)



SESSION_HANDLERS: dict[str, Callable[[Any, MAVLinkMessage, float, bool], None]] = {
    "COMMAND_LONG": LandingSession._h_command,
    "COMMAND_INT": LandingSession._h_command,
}
