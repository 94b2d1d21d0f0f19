"""The companion daemon: one asyncio loop joining the autopilot, the camera and the landing core.

What runs in the loop (all non-blocking):

- links (:mod:`companion.transport`): every received message is dispatched
  by :meth:`Daemon.on_message`; telemetry becomes measurement samples
  (:mod:`companion.telemetry`) stamped on the companion clock through
  TIMESYNC (:mod:`companion.timesync`) and goes to the core;
- HEARTBEAT 1 Hz as MAV_TYPE_ONBOARD_CONTROLLER / component 191;
- TIMESYNC requests; stream requests (MAV_CMD_SET_MESSAGE_INTERVAL) and the
  check that the streams arrive;
- the control loop at ``control_hz`` on absolute deadlines: while a landing
  is active, ``core.step(t)`` -> SET_ATTITUDE_TARGET through the autopilot
  adapter (:mod:`companion.adapters`), stale-input checks, phase STATUSTEXT,
  sd_notify watchdog fed only while healthy;
- GCS commands (COMMAND_LONG / COMMAND_INT to component 191): MAV_CMD_NAV_LAND
  with param2 = 2 or MAV_CMD_USER_1 start a landing, MAV_CMD_USER_2 aborts;
- live figures as NAMED_VALUE_FLOAT / DEBUG_VECT.

The camera runs in a thread (:mod:`companion.camera_worker`).  The landing
core (``guidance.lander.Lander``) is sans-IO: the daemon hands it samples with
their own times and asks for setpoints; it never sees a socket.

Landing protocol towards the GCS (MAVLink's long-running command): checks
fail -> COMMAND_ACK DENIED and the reason in STATUSTEXT; checks pass ->
IN_PROGRESS (progress 0) at once, IN_PROGRESS again when the autopilot shows
the offboard mode and at every phase change (progress from the phase), and a
final ACCEPTED on touchdown, CANCELLED after a GCS abort or FAILED (autopilot
refused the mode, pilot took over, stale inputs ...; reason in STATUSTEXT).  Abort -> ACCEPTED; the core climbs / holds, then hands back
to the autopilot's hold mode.  A mode change away from ours (the pilot took
over) stops the setpoint stream before the next control tick.
"""

from __future__ import annotations

import asyncio
import logging
import math
import signal
import sys
import threading
import time
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from .adapters import Adapter, AdapterState, flavour_from_heartbeat, make_adapter
from .config import CompanionConfig
from .frames import GeoRef
from .mavlink_codec import MavCodec, MAVLinkMessage, mavlink
from .timesync import TimeSync
from . import telemetry as tm
from .transport import MavEndpoint

log = logging.getLogger("precland.daemon")

MAV_CMD_USER_1 = 31010
MAV_CMD_USER_2 = 31011
PRECISION_LAND_REQUIRED = 2  # PRECISION_LAND_MODE_REQUIRED, NAV_LAND param2
MAX_FUTURE_STAMP_S = 0.2  # a sample may not claim to be from later than its arrival (+ mapping noise)
MAV_RESULT_CANCELLED = getattr(mavlink, "MAV_RESULT_CANCELLED", 6)  # common.xml; missing from older pymavlink

# Streams we ask for: config field -> message id / name.
STREAMS = {
    "attitude_quaternion_hz": (mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, "ATTITUDE_QUATERNION"),
    "highres_imu_hz": (mavlink.MAVLINK_MSG_ID_HIGHRES_IMU, "HIGHRES_IMU"),
    "global_position_int_hz": (mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, "GLOBAL_POSITION_INT"),
    "local_position_ned_hz": (mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, "LOCAL_POSITION_NED"),
    "altitude_hz": (mavlink.MAVLINK_MSG_ID_ALTITUDE, "ALTITUDE"),
    "distance_sensor_hz": (mavlink.MAVLINK_MSG_ID_DISTANCE_SENSOR, "DISTANCE_SENSOR"),
}
# With signing on, these must be signed to have any effect; telemetry may come unsigned.
_MUST_BE_SIGNED = {mavlink.MAVLINK_MSG_ID_COMMAND_LONG, mavlink.MAVLINK_MSG_ID_COMMAND_INT}

_PHASE_PROGRESS = {"IDLE": 0, "RENDEZVOUS": 10, "ACQUISITION": 40, "TRACKING": 60, "DESCENT": 75, "FINAL": 90, "LANDED": 100, "ABORT": 0}


class StartupError(RuntimeError):
    """A problem that stops the daemon before it flies (bad key file, port in use ...)."""


@dataclass
class Counters:
    samples: dict[str, int] = field(default_factory=dict)
    rejected_samples: int = 0
    future_samples: int = 0
    unsynced_samples: int = 0
    setpoints: int = 0
    late_ticks: int = 0
    skipped_ticks: int = 0
    max_tick_late_ms: float = 0.0
    commands: int = 0
    denied: int = 0

    def sample(self, name: str) -> None:
        self.samples[name] = self.samples.get(name, 0) + 1


class RateMeter:
    """Messages per second per type over the last check window."""

    def __init__(self) -> None:
        self.counts: dict[str, int] = {}
        self._base: dict[str, int] = {}
        self._t0: float | None = None
        self.rates: dict[str, float] = {}

    def count(self, name: str) -> None:
        self.counts[name] = self.counts.get(name, 0) + 1

    def window(self, t_s: float) -> dict[str, float]:
        if self._t0 is not None and t_s > self._t0:
            dt = t_s - self._t0
            self.rates = {k: (v - self._base.get(k, 0)) / dt for k, v in self.counts.items()}
        self._t0, self._base = t_s, dict(self.counts)
        return self.rates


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
    from config.loader import from_dict
    from guidance.params import LanderConfig, load_lander_config

    if cfg.lander_inline is not None:
        return from_dict(LanderConfig, cfg.lander_inline, source=source, prefix="lander")
    return load_lander_config(cfg.lander)


def default_core_factory(cfg: CompanionConfig, flavour: str) -> Any:
    """The real landing core from guidance/ (imported late: the daemon starts without it in tests)."""
    from guidance.lander import Lander

    return Lander(load_lander_cfg(cfg), autopilot=flavour)  # type: ignore[arg-type]


def default_camera_factory(cfg: CompanionConfig, to_local: Callable[[float], float | None]) -> tuple[Callable[[], Any], Callable[[], Any]] | None:
    """(open_source, make_tracker) for the configured camera, or None when there is none."""
    if cfg.camera.source.strip().lower() in ("", "none"):
        return None
    from . import vision_glue

    return vision_glue.camera_factory(cfg, to_local)


class Daemon:
    def __init__(
        self,
        cfg: CompanionConfig,
        *,
        core_factory: Callable[[CompanionConfig, str], Any] = default_core_factory,
        camera_factory: Callable[..., Any] = default_camera_factory,
        clock: Callable[[], float] = time.monotonic,
        notifier: Any = None,
        signing_key: bytes | None = None,
    ) -> None:
        self.cfg = cfg
        self.clock = clock
        self.core_factory = core_factory
        self.camera_factory = camera_factory
        ids = cfg.identity
        self.sysid, self.compid = ids.system_id, ids.component_id
        self.ap_sys, self.ap_comp = ids.autopilot_system_id, ids.autopilot_component_id
        self.signing_key = signing_key
        self.timesync = TimeSync(
            max_rtt_s=cfg.timesync.max_rtt_s,
            min_samples=cfg.timesync.min_samples,
            converged_sigma_s=cfg.timesync.converged_sigma_s,
            reset_jump_s=cfg.timesync.reset_jump_s,
        )
        self.counters = Counters()
        self.rates = RateMeter()
        self.core_lock = threading.Lock()
        self.core: Any = None
        self.recorder: Any = None
        self.flavour: str | None = None if cfg.autopilot == "auto" else cfg.autopilot
        self.adapter: Adapter | None = None
        self.georef: GeoRef | None = None
        self._georef_fallback: GeoRef | None = None
        self.ap_seen_s: float | None = None
        self.last_rx: dict[str, float] = {}  # sample kind -> companion time of arrival
        self.yaw_enu_rad = 0.0
        self.landing = False
        self.phase = "IDLE"
        # (sys, comp, command) of the land command: IN_PROGRESS while landing, final result at the end
        self._pending_ack: tuple[int, int, int] | None = None
        self._engaged_announced = False
        self._gcs_aborted = False
        self.streams_ok: dict[str, bool] = {}
        self._streams_requested_s: float | None = None
        self._stream_rechecks = 0
        self._home_requested_s: float | None = None
        self.endpoints: list[MavEndpoint] = []
        self.camera: Any = None
        self.camera_configured = cfg.camera.source.strip().lower() not in ("", "none")
        self.notifier = notifier
        self.watchdog: Any = None
        self._healthy = True
        self._loop: asyncio.AbstractEventLoop | None = None
        self.last_statustext = ""
        self.t_last_setpoint_s: float | None = None
        self.t_stop_commanding_s: float | None = None
        self._tick_late_s = 0.0
        self._t_landed: float | None = None
        self._skipped_last = False
        self._core_created_s = 0.0
        self._core_flew = False
        self._t_altitude_msg: float | None = None
        self._p_ref_hpa: float | None = None
        self._mono_ref_m: float | None = None  # ALTITUDE.altitude_monotonic at home level
        self._rel_alt_m: float | None = None
        self._thrust_mode_recorded: str | None = None
        self.landed_hold_s = 1.0

    # =================================================================== setup
    def _make_codec(self) -> MavCodec:
        return MavCodec(
            self.sysid,
            self.compid,
            signing_key=self.signing_key,
            accept_unsigned=(lambda mid: mid not in _MUST_BE_SIGNED) if self.signing_key else None,
        )

    async def open_links(self) -> None:
        specs = [("autopilot", self.cfg.links.autopilot)]
        if self.cfg.links.gcs:
            specs.append(("gcs", self.cfg.links.gcs))
        for name, url in specs:
            # Replies go to whoever sends the autopilot's messages (on the GCS link: anyone valid).
            flt = (lambda m: m.get_srcSystem() == self.ap_sys) if name == "autopilot" else None
            ep = MavEndpoint(name, url, self._make_codec(), self.on_message, tap=self._tap, clock=self.clock, peer_filter=flt)
            try:
                await ep.open()
            except OSError as err:
                raise StartupError(f"cannot open {name} link {url}: {err.strerror or err}") from None
            self.endpoints.append(ep)
            log.info("link %s up: %s (local port %s)", name, url, ep.transport.local_port)

    @property
    def autopilot_link(self) -> MavEndpoint:
        return self.endpoints[0]

    def _tap(self, direction: str, raw: bytes, t_s: float) -> None:
        rec = self.recorder
        if rec is None:
            return
        if direction == "in":
            rec.mavlink_in(t_s, raw)
        else:
            rec.mavlink_out(t_s, raw)

    def send(self, msg: MAVLinkMessage, *, gcs_too: bool = False) -> None:
        """To the autopilot link (the autopilot routes to the GCS), and to a direct GCS link if asked."""
        if not self.endpoints:
            return
        self.endpoints[0].send(msg)
        if gcs_too:
            for ep in self.endpoints[1:]:
                ep.send(msg)

    def _ensure_core(self, t_s: float) -> None:
        """Create the landing core (and its flight record) once the flavour is known."""
        if self.core is not None or self.flavour is None:
            return
        core = self.core_factory(self.cfg, self.flavour)
        self._core_created_s = t_s
        self._core_flew = False
        if self.cfg.record_dir:
            try:
                from .flight_record import FlightRecorder, RecordingLander
                from config.loader import to_dict

                self.recorder = FlightRecorder.create(
                    self.cfg.record_dir,
                    t_s=t_s,
                    autopilot=self.flavour,
                    lander_config=getattr(core, "cfg", None),
                    meta={"companion": to_dict(self.cfg)},
                )
                core = RecordingLander(core, self.recorder, clock=self.clock)
                log.info("flight record: %s", self.recorder.directory)
            except Exception as err:  # noqa: BLE001 - no record is bad, not flying is worse
                log.error("flight record disabled: %s", err)
                self.recorder = None
        self.core = core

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

    # ================================================================ messages
    def on_message(self, msg: MAVLinkMessage, t_rx: float) -> None:
        mtype = msg.get_type()
        src, comp = msg.get_srcSystem(), msg.get_srcComponent()
        from_ap = src == self.ap_sys and comp == self.ap_comp
        if from_ap:
            self.rates.count(mtype)
        handler = _HANDLERS.get(mtype)
        if handler is not None:
            handler(self, msg, t_rx, from_ap)

    def _h_heartbeat(self, msg: MAVLinkMessage, t: float, from_ap: bool) -> None:
        if not from_ap:
            return
        self.ap_seen_s = t
        first = self.adapter is None
        if self.adapter is None:
            seen = flavour_from_heartbeat(msg)
            if self.flavour is None:
                if seen is None:
                    log.warning("autopilot type %s unknown: set autopilot: px4|ardupilot", msg.autopilot)
                    return
                self.flavour = seen
            elif seen is not None and seen != self.flavour:
                log.warning("config says %s but the heartbeat says %s: using %s", self.flavour, seen, self.flavour)
            kw: dict[str, Any] = dict(target_system=self.ap_sys, target_component=self.ap_comp)
            if self.flavour == "ardupilot":
                kw["use_thrust"] = self.cfg.ardupilot.use_thrust
            self.adapter = make_adapter(self.flavour, send=self.send, **kw)
            log.info("autopilot: %s (sysid %d)", self.flavour, self.ap_sys)
            self._ensure_core(t)
        lost = self.adapter.on_heartbeat(msg, t)
        if lost is not None:
            self._pilot_took_over(t, lost)
        if first:
            self._request_streams(t)

    def _h_timesync(self, msg: MAVLinkMessage, t: float, from_ap: bool) -> None:
        if msg.tc1 != 0 and not from_ap:
            return  # an answer meant for someone else's request
        reply = self.timesync.on_timesync(t, int(msg.tc1), int(msg.ts1))
        if reply is not None:
            self.send(mavlink.MAVLink_timesync_message(*reply))

    def _feed(self, kind: str, method: str, sample: Any, t_rx: float) -> None:
        if sample is None:
            self.counters.rejected_samples += 1
            return
        t_sample = getattr(sample, "t_s", None)
        if t_sample is None or not math.isfinite(t_sample) or t_sample > t_rx + MAX_FUTURE_STAMP_S:
            # A sample stamped after its own arrival is a corrupt time_boot_ms / time_usec
            # (or a timesync step): the filters only move forward in time, so one such
            # sample would make them refuse every later, correct one.  Drop it, count it.
            self.counters.future_samples += 1
            return
        self.last_rx[kind] = t_rx
        self.counters.sample(kind)
        core = self.core
        if core is None:
            return
        with self.core_lock:
            getattr(core, method)(sample)

    def _to_local(self, t_remote_s: float) -> float | None:
        return self.timesync.to_local(t_remote_s)

    def _synced(self) -> bool:
        if self.timesync.converged:
            return True
        self.counters.unsynced_samples += 1
        return False

    def _h_attitude_q(self, msg: MAVLinkMessage, t: float, from_ap: bool) -> None:
        if not from_ap or not self._synced():
            return
        s = tm.attitude_from_quaternion(msg, self._to_local)
        if s is not None:
            self.yaw_enu_rad = float(s.R_e_q.as_euler("ZYX")[0])
        self._feed("attitude", "on_attitude", s, t)

    def _h_imu(self, msg: MAVLinkMessage, t: float, from_ap: bool) -> None:
        if from_ap and self._synced():
            self._feed("imu", "on_imu", tm.imu_from_highres(msg, self._to_local), t)

    def _h_global(self, msg: MAVLinkMessage, t: float, from_ap: bool) -> None:
        src = msg.get_srcSystem()
        if from_ap:
            self._rel_alt_m = msg.relative_alt * 1e-3
            if self._georef_fallback is None:
                self._georef_fallback = tm.georef_from_global(msg)
            ref = self._ref(t)
            if ref is not None and self._synced():
                self._feed("nav", "on_nav", tm.nav_from_global_position(msg, ref, self._to_local), t)
        elif src == self.cfg.target.system_id and self.cfg.target.source == "GLOBAL_POSITION_INT":
            ref = self._ref(t)
            if ref is not None:
                self._feed("target", "on_target_gps", tm.target_from_global_position(msg, ref, t), t)

    def _h_follow_target(self, msg: MAVLinkMessage, t: float, from_ap: bool) -> None:
        if msg.get_srcSystem() != self.cfg.target.system_id or self.cfg.target.source != "FOLLOW_TARGET":
            return
        ref = self._ref(t)
        if ref is not None:
            self._feed("target", "on_target_gps", tm.target_from_follow_target(msg, ref, t), t)

    def _ref(self, t: float) -> GeoRef | None:
        """HOME_POSITION if we have it; after 3 s without it, the first vehicle fix (at ground level)."""
        if self.georef is not None:
            return self.georef
        if self._georef_fallback is not None and self.ap_seen_s is not None and self._home_requested_s is not None:
            if t - self._home_requested_s > 3.0:
                self.georef = self._georef_fallback
                log.warning("no HOME_POSITION: local frame about the first GPS fix")
        return self.georef

    def _h_home(self, msg: MAVLinkMessage, t: float, from_ap: bool) -> None:
        if not from_ap:
            return
        ref = tm.georef_from_home(msg)
        if ref is None:
            return
        if self.georef is None:
            self.georef = ref
            log.info("home: %.7f %.7f %.1f m", ref.lat_deg, ref.lon_deg, ref.alt_m)
        elif not self.landing and float(np.linalg.norm(self.georef.to_enu(ref.lat_deg, ref.lon_deg, ref.alt_m))) > 0.5:
            log.info("home moved; local frame follows (no landing active), fresh landing core")
            self.georef = ref
            self._new_core_after_landing(t)  # its filters hold positions in the old frame

    def _h_altitude(self, msg: MAVLinkMessage, t: float, from_ap: bool) -> None:
        if from_ap and self._synced():
            self._t_altitude_msg = t
            if self._mono_ref_m is None:
                # Fixed once: the barometer's reading at home level, so it then drifts on its own (2.24).
                mono, rel = float(msg.altitude_monotonic), float(msg.altitude_relative)
                if not (math.isfinite(mono) and math.isfinite(rel)):
                    return
                self._mono_ref_m = mono - rel
            self._feed("baro", "on_baro", tm.baro_from_altitude(msg, self._to_local, self._mono_ref_m), t)

    def _h_scaled_pressure(self, msg: MAVLinkMessage, t: float, from_ap: bool) -> None:
        """Barometer from raw pressure when the autopilot sends no ALTITUDE (ArduPilot's default).

        The reference (home-level) pressure is fixed once, from the first pressure and the
        autopilot's height above home at that moment; after that the barometer drifts on its
        own, as (2.24) models it.
        """
        if not from_ap or not self._synced():
            return
        if self._t_altitude_msg is not None and t - self._t_altitude_msg < 2.0:
            return  # ALTITUDE is there: use it
        if self._p_ref_hpa is None:
            if self._rel_alt_m is None or not (100.0 < float(msg.press_abs) < 1200.0):
                return
            self._p_ref_hpa = tm.reference_pressure_hpa(float(msg.press_abs), self._rel_alt_m)
        self._feed("baro", "on_baro", tm.baro_from_scaled_pressure(msg, self._p_ref_hpa, self._to_local), t)

    def _h_distance(self, msg: MAVLinkMessage, t: float, from_ap: bool) -> None:
        if from_ap and self._synced():
            s = tm.range_from_distance_sensor(msg, self._to_local)
            if s is not None or msg.orientation == mavlink.MAV_SENSOR_ROTATION_PITCH_270:
                self._feed("range", "on_range", s, t)

    def _h_command_ack(self, msg: MAVLinkMessage, t: float, from_ap: bool) -> None:
        if not from_ap or self.adapter is None:
            return
        if getattr(msg, "target_system", 0) not in (0, self.sysid) or getattr(msg, "target_component", 0) not in (0, self.compid):
            return
        if msg.command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL and msg.result != mavlink.MAV_RESULT_ACCEPTED:
            log.warning("autopilot refused a stream rate (result %d)", msg.result)
        self.adapter.on_command_ack(msg, t)

    def _h_param_value(self, msg: MAVLinkMessage, t: float, from_ap: bool) -> None:
        if from_ap and self.adapter is not None:
            self.adapter.on_param_value(msg, t)

    def _h_command(self, msg: MAVLinkMessage, t: float, from_ap: bool) -> None:
        if msg.target_system != self.sysid or msg.target_component != self.compid:
            return  # broadcasts and commands for the autopilot are not ours to act on
        self.counters.commands += 1
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        cmd = int(msg.command)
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

    # ================================================================ GCS side
    def _ack(self, dst: tuple[int, int], command: int, result: int, progress: int = 0) -> None:
        # On every link: the command may have come over the direct GCS link or via the autopilot's router;
        # the ACK's target fields tell other GCSs it is not theirs.
        self.send(mavlink.MAVLink_command_ack_message(command, result, progress, 0, dst[0], dst[1]), gcs_too=True)

    def _deny(self, dst: tuple[int, int], command: int, reason: str) -> None:
        self.counters.denied += 1
        log.warning("landing denied: %s", reason)
        self.statustext(f"precland denied: {reason}", mavlink.MAV_SEVERITY_WARNING)
        self._ack(dst, command, mavlink.MAV_RESULT_DENIED)

    def statustext(self, text: str, severity: int = mavlink.MAV_SEVERITY_INFO) -> None:
        """STATUSTEXT (50 chars a chunk; longer texts go out as MAVLink 2 chunks with one id)."""
        self.last_statustext = text
        log.info("statustext %s", text)
        data = text.encode("utf-8", "replace")
        if self.recorder is not None:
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
        self.statustext(f"precland: {reason}", severity)
        log.info("landing ended: %s", reason)
        if self.recorder is not None:
            self.recorder.event(t, "landing_end", reason=reason)
        self._new_core_after_landing(t)
        self._thrust_mode_recorded = None
        self.phase = "IDLE"

    def _pilot_took_over(self, t: float, reason: str) -> None:
        if not self.landing:
            return
        with self.core_lock:
            self.core.abort(t, reason)
        self._end_landing(t, reason, to_hold=False, severity=mavlink.MAV_SEVERITY_WARNING)

    # ============================================================== periodic
    def _heartbeat(self) -> None:
        status = mavlink.MAV_STATE_ACTIVE if self.landing else mavlink.MAV_STATE_STANDBY
        self.send(
            mavlink.MAVLink_heartbeat_message(
                mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, status, 3
            ),
            gcs_too=True,
        )

    def _request_streams(self, t: float) -> None:
        self._streams_requested_s = t
        for key, (mid, _name) in STREAMS.items():
            hz = getattr(self.cfg.streams, key)
            if hz <= 0:
                continue
            self.send(self._cmd(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, float(mid), 1e6 / hz))
        self._request_home(t)

    def _request_home(self, t: float) -> None:
        self._home_requested_s = t
        self.send(self._cmd(mavlink.MAV_CMD_REQUEST_MESSAGE, float(mavlink.MAVLINK_MSG_ID_HOME_POSITION)))

    def _cmd(self, command: int, *params: float) -> MAVLinkMessage:
        p = list(params) + [0.0] * (7 - len(params))
        return mavlink.MAVLink_command_long_message(self.ap_sys, self.ap_comp, command, 0, *p)

    def _check_streams(self, t: float) -> None:
        rates = self.rates.window(t)
        if self._streams_requested_s is None or t - self._streams_requested_s < self.cfg.streams.check_after_s:
            return
        missing = []
        for key, (_mid, name) in STREAMS.items():
            hz = getattr(self.cfg.streams, key)
            if hz <= 0:
                continue
            ok = rates.get(name, 0.0) >= self.cfg.streams.min_fraction * hz
            self.streams_ok[name] = ok
            if not ok:
                missing.append(f"{name} {rates.get(name, 0.0):.0f}/{hz:.0f} Hz")
        if missing and self._stream_rechecks < 3:
            self._stream_rechecks += 1
            log.warning("streams below the asked rate: %s; asking again", ", ".join(missing))
            self._request_streams(t)
        if self.georef is None and self._home_requested_s is not None and t - self._home_requested_s > 2.0:
            self._request_home(t)

    async def _every(self, period_s: float, fn: Callable[[float], None], *, track: bool = False) -> None:
        """Call ``fn(t)`` on absolute deadlines (no drift from the work's own duration)."""
        next_t = self.clock()
        while True:
            now = self.clock()
            if track:
                self._tick_late_s = now - next_t
            try:
                fn(now)
            except Exception:  # noqa: BLE001 - a periodic job must survive a bug in one run
                log.exception("periodic %s failed", getattr(fn, "__name__", fn))
            next_t += period_s
            now = self.clock()
            if next_t < now - period_s:  # fell far behind (suspend, debugger): do not burst
                next_t = now
            await asyncio.sleep(max(0.0, next_t - now))

    def _slow_tick(self, t: float) -> None:
        """1 Hz: heartbeat, streams, params, timesync, status line, record rotation."""
        self._heartbeat()
        if self.ap_seen_s is not None:
            self._check_streams(t)
            if self.adapter is not None:
                self.adapter.prepare(t)
        st = self.status_line(t)
        log.info("%s", st)
        if self.notifier is not None:
            self.notifier.status(st)
        if not self.landing and self.core is not None and t - self._core_created_s > self.cfg.record_idle_s:
            self._new_core_after_landing(t)
        if self.recorder is not None:
            ts = self.timesync.status()
            # lets tools put record times (companion clock) beside autopilot / sitl times
            self.recorder.event(t, "timesync", converged=ts.converged, offset_s=ts.offset_s if ts.samples else None,
                                drift_ppm=ts.drift_ppm, sigma_s=ts.sigma_s if ts.samples else None)
            self.recorder.tick(t)

    def _timesync_tick(self, t: float) -> None:
        if self.ap_seen_s is not None:
            self.send(mavlink.MAVLink_timesync_message(*TimeSync.request(t)))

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
        """Live figures for a GCS plot: NAMED_VALUE_FLOAT per core status key, DEBUG_VECT for P_r."""
        if self.core is None or (not self.landing and int(t * self.cfg.status_hz) % max(1, int(self.cfg.status_hz)) != 0):
            return
        try:
            with self.core_lock:
                status = dict(self.core.status())
        except Exception:  # noqa: BLE001
            return
        ms = int(((self.timesync.to_remote(t) or t) * 1e3)) & 0xFFFFFFFF
        for k, v in list(status.items())[:16]:
            try:
                fv = float(v)
            except (TypeError, ValueError):
                continue
            if math.isfinite(fv):
                self.send(mavlink.MAVLink_named_value_float_message(ms, k[:10].encode(), fv), gcs_too=True)
        rel = [status.get(k) for k in ("rel_x_m", "rel_y_m", "rel_z_m")]
        if all(isinstance(v, (int, float)) and math.isfinite(v) for v in rel):
            self.send(mavlink.MAVLink_debug_vect_message(b"PL_REL", int(t * 1e6), *map(float, rel)), gcs_too=True)

    def status_line(self, t: float) -> str:
        ts = self.timesync.status()
        cam = self.camera.stats if self.camera is not None else None
        ad = self.adapter
        parts = [
            f"ap={self.flavour or '?'}",
            f"mode={ad.mode_name(ad.custom_mode) if ad else '?'}",
            f"armed={int(ad.armed) if ad else 0}",
            f"landing={int(self.landing)}",
            f"phase={self.phase}",
            f"adapter={ad.state.value if ad else '-'}",
            f"tsync={'ok' if ts.converged else 'wait'}({ts.samples},{ts.sigma_s * 1e3:.2f}ms,{ts.drift_ppm:.0f}ppm)",
            f"att={self.rates.rates.get('ATTITUDE_QUATERNION', 0):.0f}Hz",
            "streams=" + (("low:" + ",".join(k for k, v in self.streams_ok.items() if not v))
                          if not all(self.streams_ok.values()) else ("ok" if self.streams_ok else "?")),
            f"cam={('%d/%d' % (cam.detections, cam.frames)) if cam else 'none'}"
            + (f"(old {cam.too_old})" if cam and cam.too_old else ""),
            f"sp={self.counters.setpoints}",
            f"rej={self.counters.rejected_samples}",
            f"future={self.counters.future_samples}",
            f"bad={sum(ep.codec.stats.bad_data for ep in self.endpoints)}",
            f"late={self.counters.late_ticks}/{self.counters.max_tick_late_ms:.0f}ms",
            f"skip={self.counters.skipped_ticks}",
        ]
        return "status " + " ".join(parts)

    # =================================================================== run
    async def run(self, stop: asyncio.Event | None = None) -> None:
        self._loop = asyncio.get_running_loop()
        # The camera thread runs Python between the GIL-free detector calls; a 5 ms default switch
        # interval would let it hold the loop off for whole control periods.
        sys.setswitchinterval(0.001)
        stop = stop or asyncio.Event()
        await self.open_links()
        self._start_camera()
        if self.notifier is not None:
            from .sdnotify import WatchdogFeeder

            self.watchdog = WatchdogFeeder.from_env(self.notifier)
            self.notifier.ready("links up")
        tasks = [
            asyncio.ensure_future(self._every(1.0 / self.cfg.control_hz, self.control_tick, track=True)),
            asyncio.ensure_future(self._every(1.0, self._slow_tick)),
            asyncio.ensure_future(self._every(1.0 / self.cfg.timesync.request_hz, self._timesync_tick)),
            asyncio.ensure_future(self._every(1.0 / self.cfg.status_hz, self._debug_tick)),
        ]
        self._heartbeat()
        try:
            await stop.wait()
        finally:
            for tk in tasks:
                tk.cancel()
            await asyncio.gather(*tasks, return_exceptions=True)
            self.shutdown()

    def shutdown(self) -> None:
        t = self.clock()
        if self.landing and self.adapter is not None:
            # Leaving mid-landing: hand the vehicle to the autopilot's hold rather than let it time out.
            self.adapter.release(t, to_hold=True)
            self.statustext("precland: daemon stopping, autopilot hold", mavlink.MAV_SEVERITY_WARNING)
            self.landing = False
        if self.notifier is not None:
            self.notifier.stopping("stopping")
        if self.camera is not None:
            self.camera.stop()
        if self.recorder is not None:
            try:
                self.recorder.close(t, keep=self._core_flew)
            except Exception:  # noqa: BLE001
                pass
        for ep in self.endpoints:
            ep.close()

    def _start_camera(self) -> None:
        if not self.camera_configured:
            return
        from .camera_worker import CameraWorker

        made = self.camera_factory(self.cfg, self._to_local)
        if made is None:
            self.camera_configured = False
            return
        open_source, make_tracker = made
        loop = self._loop
        assert loop is not None

        def deliver(result: Any, frame: Any, t_done: float) -> None:
            loop.call_soon_threadsafe(self._on_detection, result)

        self.camera = CameraWorker(open_source, make_tracker, lambda: self.core, self.core_lock, deliver, clock=self.clock,
                                   max_age_s=self.cfg.camera.max_age_s)
        self.camera.start()

    def _on_detection(self, result: Any) -> None:
        core = self.core
        if core is None:
            return
        with self.core_lock:
            core.on_frame_detections(result)


_HANDLERS: dict[str, Callable[[Daemon, MAVLinkMessage, float, bool], None]] = {
    "HEARTBEAT": Daemon._h_heartbeat,
    "TIMESYNC": Daemon._h_timesync,
    "ATTITUDE_QUATERNION": Daemon._h_attitude_q,
    "HIGHRES_IMU": Daemon._h_imu,
    "GLOBAL_POSITION_INT": Daemon._h_global,
    "FOLLOW_TARGET": Daemon._h_follow_target,
    "HOME_POSITION": Daemon._h_home,
    "ALTITUDE": Daemon._h_altitude,
    "SCALED_PRESSURE": Daemon._h_scaled_pressure,
    "DISTANCE_SENSOR": Daemon._h_distance,
    "COMMAND_ACK": Daemon._h_command_ack,
    "PARAM_VALUE": Daemon._h_param_value,
    "COMMAND_LONG": Daemon._h_command,
    "COMMAND_INT": Daemon._h_command,
}


def install_signal_handlers(stop: asyncio.Event) -> None:
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        try:
            loop.add_signal_handler(sig, stop.set)
        except (NotImplementedError, RuntimeError):  # pragma: no cover - not on Linux
            pass
