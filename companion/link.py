"""The daemon's link side: MAVLink intake, TIMESYNC, stream health and the autopilot handshakes.

Everything the companion learns from the autopilot arrives here: each received message is
dispatched by :meth:`LinkSide.on_message` to a ``_h_*`` handler; telemetry becomes measurement
samples (:mod:`companion.telemetry`) stamped on the companion clock through TIMESYNC
(:mod:`companion.timesync`) and is handed to the landing core by :meth:`LinkSide._feed`.  It also
sends what keeps the link alive: HEARTBEAT (1 Hz, MAV_TYPE_ONBOARD_CONTROLLER), TIMESYNC
requests, the stream requests (MAV_CMD_SET_MESSAGE_INTERVAL) and the check that those streams
arrive, and it builds the autopilot adapter (:mod:`companion.adapters`) from the first heartbeat.

What to do with a landing (GCS commands, the control tick, hand-back) is the landing session's
job (:mod:`companion.session`); the two meet in :class:`companion.daemon.Daemon`.  The three
session hooks this side calls are declared at the end of :class:`LinkSide`.
"""

from __future__ import annotations

import logging
import math
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from estimation.rotations import quat_to_matrix, yaw_from_matrix

from .adapters import Adapter, flavour_from_heartbeat, make_adapter
from .config import CompanionConfig
from .frames import GeoRef
from .mavlink_codec import MavCodec, MAVLinkMessage, mavlink
from .timesync import TimeSync
from . import telemetry as tm
from .transport import MavEndpoint

log = logging.getLogger("precland.daemon")

ORPHAN_WINDOW_S = 5.0  # after our first heartbeat: the autopilot in our offboard mode then is our predecessor's
MAX_FUTURE_STAMP_S = 0.2  # a sample may not claim to be from later than its arrival (+ mapping noise)

# Streams we ask for: config field -> message id / name.
STREAMS = {
    "attitude_quaternion_hz": (mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, "ATTITUDE_QUATERNION"),
    "highres_imu_hz": (mavlink.MAVLINK_MSG_ID_HIGHRES_IMU, "HIGHRES_IMU"),
    "global_position_int_hz": (mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, "GLOBAL_POSITION_INT"),
    "local_position_ned_hz": (mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, "LOCAL_POSITION_NED"),
    "altitude_hz": (mavlink.MAVLINK_MSG_ID_ALTITUDE, "ALTITUDE"),
    "distance_sensor_hz": (mavlink.MAVLINK_MSG_ID_DISTANCE_SENSOR, "DISTANCE_SENSOR"),
    "extended_sys_state_hz": (mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, "EXTENDED_SYS_STATE"),
}
# With signing on, these must be signed to have any effect; telemetry may come unsigned.
_MUST_BE_SIGNED = {mavlink.MAVLINK_MSG_ID_COMMAND_LONG, mavlink.MAVLINK_MSG_ID_COMMAND_INT}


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
    reboots: int = 0  # autopilot reboots seen (time_boot_ms went back)
    foreign_commands: int = 0  # from a system that is neither a configured GCS nor ours: refused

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



# how often the signing clocks are stored while running; a signed command is stored as it arrives
# (LinkSide.on_message), so a crash after it cannot open a replay of it (at a clean shutdown nothing
# is lost; a power cut can lose the last writes: they are not fsynced, see save_signing_state)
_SIGNING_SAVE_PERIOD_S = 5.0
_SIGNING_URGENT_MIN_S = 0.05


class LinkSide:
    """Link state and message handlers (a base of :class:`companion.daemon.Daemon`)."""

    def _init_link(self, cfg: CompanionConfig, clock: Callable[[], float], signing_key: bytes | None) -> None:
        self.cfg = cfg
        self.clock = clock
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
        self.flavour: str | None = None if cfg.autopilot == "auto" else cfg.autopilot
        self.adapter: Adapter | None = None
        self.georef: GeoRef | None = None
        self._georef_fallback: GeoRef | None = None
        self.ap_seen_s: float | None = None
        self.last_rx: dict[str, float] = {}  # sample kind -> companion time of arrival
        self.yaw_enu_rad = 0.0
        self.streams_ok: dict[str, bool] = {}
        self._streams_requested_s: float | None = None
        self._stream_rechecks = 0
        self._home_requested_s: float | None = None
        self.endpoints: list[MavEndpoint] = []
        self._t_altitude_msg: float | None = None
        self._p_ref_hpa: float | None = None
        self._mono_ref_m: float | None = None  # ALTITUDE.altitude_monotonic at home level
        self._rel_alt_m: float | None = None
        self._ap_boot_ms: int | None = None  # the autopilot's last ATTITUDE_QUATERNION.time_boot_ms (reboot check)

    # The handler of each message type, filled in by the Daemon (link + session handlers).
    _handlers: dict[str, Callable[[Any, MAVLinkMessage, float, bool], None]] = {}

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
        self._restore_signing_state()

    # ------------------------------------------------------------ signing clock across restarts
    def _restore_signing_state(self) -> None:
        """With signing on, continue each link's signing clock from the stored one
        (companion.signing_state: replays refused across a restart, our timestamps never go back)."""
        from .config import signing_state_path
        from .signing_state import load_signing_state

        self._signing_state_file = signing_state_path(self.cfg) if self.signing_key else None
        self._signing_saved: dict[str, Any] = {}
        self._signing_save_warned = False
        if self._signing_state_file is None:
            return
        stored = load_signing_state(self._signing_state_file)
        for ep in self.endpoints:
            if ep.name in stored:
                ep.codec.restore_signing(stored[ep.name])
        log.info("MAVLink signing state: %s (%s)", self._signing_state_file,
                 "restored " + ", ".join(sorted(set(stored) & {ep.name for ep in self.endpoints}))
                 if stored else "first start")
        self.save_signing_state(wait=True)

    def save_signing_state(self, wait: bool = False, urgent: bool = False) -> None:
        """Store the links' signing clocks if they moved (every _SIGNING_SAVE_PERIOD_S, at once when
        ``urgent`` (a signed command arrived), and at start-up and shutdown with ``wait``, fsynced).

        The snapshot is taken here; the write (with its fsync: an SD card can take half a second
        under load) runs in a thread, never on the control loop.  A write that fails is warned
        about once; the landing never depends on it."""
        path = getattr(self, "_signing_state_file", None)
        if path is None:
            return
        now = {ep.name: ep.codec.signing_snapshot() for ep in self.endpoints}
        if now == self._signing_saved:
            return
        t_now = self.clock()
        urgent = urgent or getattr(self, "_signing_urgent", False)
        since = t_now - getattr(self, "_signing_saved_t", -math.inf)
        if not wait and since < (_SIGNING_URGENT_MIN_S if urgent else _SIGNING_SAVE_PERIOD_S):
            self._signing_urgent = urgent  # a flood of signed commands: one write per 50 ms, the rest on the tick
            return
        busy = getattr(self, "_signing_writer", None)
        if busy is not None and busy.is_alive():
            if not wait:
                # the last write is still going (a few ms): the next tick (1 Hz) writes the newer
                # state, at once if this one was urgent
                self._signing_urgent = urgent
                return
            busy.join(5.0)
        self._signing_saved_t = t_now
        self._signing_urgent = False
        self._signing_saved = now
        t = threading.Thread(target=self._write_signing_state, args=(path, now, wait), name="signing-state", daemon=True)
        self._signing_writer = t
        t.start()
        if wait:
            t.join(5.0)

    def _write_signing_state(self, path: Path, states: dict[str, Any], fsync: bool = False) -> None:
        from .signing_state import save_signing_state

        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            save_signing_state(path, states, fsync=fsync)
        except OSError as err:
            self._signing_saved = {}  # try again next time
            if not self._signing_save_warned:
                log.warning("MAVLink signing state %s cannot be written (%s): replays are refused only "
                            "until the next restart", path, err.strerror or err)
                self._signing_save_warned = True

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

    def on_message(self, msg: MAVLinkMessage, t_rx: float) -> None:
        mtype = msg.get_type()
        src, comp = msg.get_srcSystem(), msg.get_srcComponent()
        from_ap = src == self.ap_sys and comp == self.ap_comp
        if msg.get_msgId() in _MUST_BE_SIGNED and getattr(self, "_signing_state_file", None) is not None:
            # Start storing the stream's timestamp before the command acts (the write, a few ms, runs
            # in a thread): with only the periodic save, a crash (SIGKILL, a watchdog restart) within
            # _SIGNING_SAVE_PERIOD_S of a signed "land" left its timestamp unstored, and the recorded
            # command was obeyed again after the restart.
            self.save_signing_state(urgent=True)
        elif getattr(self, "_signing_urgent", False):
            # a command's save deferred (one write per 50 ms, or one still running): flushed by the next
            # message (attitude streams at 50-100 Hz), not by the 1 Hz tick
            self.save_signing_state()
        if from_ap:
            self.rates.count(mtype)
        handler = self._handlers.get(mtype)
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
                kw["max_guid_timeout_s"] = self.cfg.ardupilot.max_guid_timeout_s
            self.adapter = make_adapter(self.flavour, send=self.send, **kw)
            log.info("autopilot: %s (sysid %d)", self.flavour, self.ap_sys)
            self._ensure_core(t)
        lost = self.adapter.on_heartbeat(msg, t)
        if lost is not None:
            self._pilot_took_over(t, lost)
        if first:
            self._first_heartbeat_s = t
            self._request_streams(t)
        self._check_orphan(t)

    def _check_orphan(self, t: float) -> None:
        """Just started and the autopilot is armed in *our* offboard mode with no landing of ours: the
        previous daemon died mid-landing (SIGKILL, crash, power) and systemd restarted us.  Nobody
        streams setpoints: ArduPilot's GUIDED_NOGPS would level and hover without holding position
        (GUID_TIMEOUT), so hand it to the hold mode, as a clean stop does.  Only in the first
        ORPHAN_WINDOW_S after our first heartbeat, once: later, another program may have chosen
        that mode and we never fight it.  Never resumes the landing."""
        ad = self.adapter
        t0 = getattr(self, "_first_heartbeat_s", None)
        if (ad is None or t0 is None or getattr(self, "_orphan_checked", False) or self.landing
                or getattr(self, "sensor", None) is not None):
            return
        if t - t0 > ORPHAN_WINDOW_S:
            self._orphan_checked = True
            return
        if ad.armed and ad.custom_mode == ad.offboard_mode:
            self._orphan_checked = True
            name = ad.mode_name(ad.custom_mode)
            ad.hand_back_orphan(t)
            self._announce(f"precland: autopilot in {name} without a landing of ours (companion restarted?): "
                           f"asking {ad.mode_name(ad.hold_mode)}")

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

    def _check_reboot(self, t: float, time_boot_ms: int) -> None:
        """time_boot_ms going back by more than timesync.reset_jump_s: the autopilot rebooted.  Every
        autopilot stamp mapped through the old TIMESYNC would now be wrong by its former uptime,
        so the mapping is dropped at once (samples are refused until TIMESYNC re-converges), and a
        landing in progress is handed back (:meth:`_autopilot_rebooted`)."""
        last = self._ap_boot_ms
        self._ap_boot_ms = time_boot_ms
        if last is None or time_boot_ms >= last - self.cfg.timesync.reset_jump_s * 1e3:
            return
        self.counters.reboots += 1
        self.timesync.restart()
        text = (f"precland: autopilot rebooted (time_boot_ms {last / 1e3:.1f} s -> {time_boot_ms / 1e3:.1f} s): "
                "clocks re-synchronising")
        log.warning("%s", text)
        self._autopilot_rebooted(t, text)

    def _h_attitude_q(self, msg: MAVLinkMessage, t: float, from_ap: bool) -> None:
        if not from_ap:
            return
        self._check_reboot(t, int(msg.time_boot_ms))
        if not self._synced():
            return
        s = tm.attitude_from_quaternion(msg, self._to_local)
        if s is not None:
            # as_euler("ZYX")[0] without scipy's Euler machinery (~40 us at 100 Hz); equal to 1e-12
            self.yaw_enu_rad = yaw_from_matrix(quat_to_matrix(s.R_e_q.as_quat()))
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

    def _h_extended_sys_state(self, msg: MAVLinkMessage, t: float, from_ap: bool) -> None:
        # the autopilot's land detector: touchdown evidence for the core (no timestamp: arrival time)
        if from_ap:
            self._feed("landed_state", "on_landed_state", tm.landed_state_from_extended_sys_state(msg, t), t)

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

    def _timesync_tick(self, t: float) -> None:
        if self.ap_seen_s is not None:
            self.send(mavlink.MAVLink_timesync_message(*TimeSync.request(t)))


    # ------------------------------------------- hooks the landing session provides
    core: Any
    core_lock: Any
    landing: bool

    def _ensure_core(self, t_s: float) -> None:
        raise NotImplementedError  # companion.session.LandingSession

    def _new_core_after_landing(self, t_s: float) -> None:
        raise NotImplementedError  # companion.session.LandingSession

    def _pilot_took_over(self, t: float, reason: str) -> None:
        raise NotImplementedError  # companion.session.LandingSession

    def _autopilot_rebooted(self, t: float, text: str) -> None:
        raise NotImplementedError  # companion.session.LandingSession

    def _announce(self, text: str) -> None:
        self.statustext(text, mavlink.MAV_SEVERITY_WARNING)  # type: ignore[attr-defined]


LINK_HANDLERS: dict[str, Callable[[Any, MAVLinkMessage, float, bool], None]] = {
    "HEARTBEAT": LinkSide._h_heartbeat,
    "TIMESYNC": LinkSide._h_timesync,
    "ATTITUDE_QUATERNION": LinkSide._h_attitude_q,
    "HIGHRES_IMU": LinkSide._h_imu,
    "GLOBAL_POSITION_INT": LinkSide._h_global,
    "FOLLOW_TARGET": LinkSide._h_follow_target,
    "HOME_POSITION": LinkSide._h_home,
    "ALTITUDE": LinkSide._h_altitude,
    "SCALED_PRESSURE": LinkSide._h_scaled_pressure,
    "DISTANCE_SENSOR": LinkSide._h_distance,
    "EXTENDED_SYS_STATE": LinkSide._h_extended_sys_state,
    "COMMAND_ACK": LinkSide._h_command_ack,
    "PARAM_VALUE": LinkSide._h_param_value,
}
