"""The simulated autopilot's MAVLink 2 face, sans IO: bytes in -> actions, streams out.

One :class:`MavlinkFace` speaks for one :class:`sitl.autopilot.Autopilot` on any
number of named links (``"api"`` = the offboard-API link PX4 SITL sends to
14540, ``"gcs"`` = the GCS link to 14550).  The driver hands it every received
datagram with :meth:`on_datagram`, calls :meth:`tick` after each autopilot step,
and sends what :meth:`poll` returns to that link's peer.  No sockets, no clock:
all times are the World's (``time_boot_ms`` = World time since boot).

What it does, as PX4 / ArduPilot do:
- HEARTBEAT (MAV_TYPE_QUADROTOR; MAV_AUTOPILOT_PX4 with the main/sub custom_mode
  encoding, or MAV_AUTOPILOT_ARDUPILOTMEGA with Copter mode numbers) and the
  telemetry streams at configurable rates; MAV_CMD_SET_MESSAGE_INTERVAL changes a
  stream on the link it arrives on, MAV_CMD_REQUEST_MESSAGE sends one now;
- a COMMAND_ACK for every COMMAND_LONG / COMMAND_INT addressed to it (ACCEPTED,
  DENIED, TEMPORARILY_REJECTED, UNSUPPORTED ...);
- SET_ATTITUDE_TARGET -> :meth:`Autopilot.on_attitude_target` (NED/FRD ->
  ENU/FLU with ``companion.frames`` only); SET_MODE; PARAM_SET / PARAM_REQUEST_*
  for the few parameters the rules depend on (COM_OF_LOSS_T, GUID_OPTIONS ...);
- TIMESYNC: answers requests (tc1 = own time in ns) and sends its own, as PX4;
- routing between links, as a real autopilot's MAVLink router: messages addressed
  to another system / component (e.g. a GCS's COMMAND_LONG for the companion,
  component 191) and broadcasts (STATUSTEXT, NAMED_VALUE_FLOAT, DEBUG_VECT,
  heartbeats ...) from one link's peer are forwarded unchanged to the other links;
- the target vehicle speaks as its own system (scenario ``target_sysid``):
  HEARTBEAT at 1 Hz and GLOBAL_POSITION_INT at its GPS rate, with its GPS bias;
- garbage, truncated frames, bad CRCs, unknown messages and bad setpoints are
  counted (see :meth:`counters`), never raised.
"""

from __future__ import annotations

import dataclasses
import math
import struct
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from companion import frames
from companion.mavlink_codec import MavCodec, mavlink, target_of
from sitl.autopilot import Autopilot, MavResult
from sitl.autopilot.core import LANDED_UNDEFINED
from sitl.autopilot.modes import Behaviour, mode_by_number, modes_of, px4_custom_mode

COMP_AUTOPILOT = mavlink.MAV_COMP_ID_AUTOPILOT1
FORCE_DISARM_MAGIC = 21196

# Streams the face can produce, by message name -> message id.
STREAM_IDS: dict[str, int] = {
    "HEARTBEAT": mavlink.MAVLINK_MSG_ID_HEARTBEAT,
    "SYS_STATUS": mavlink.MAVLINK_MSG_ID_SYS_STATUS,
    "EXTENDED_SYS_STATE": mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
    "HIGHRES_IMU": mavlink.MAVLINK_MSG_ID_HIGHRES_IMU,
    "ATTITUDE": mavlink.MAVLINK_MSG_ID_ATTITUDE,
    "ATTITUDE_QUATERNION": mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION,
    "GLOBAL_POSITION_INT": mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
    "GPS_RAW_INT": mavlink.MAVLINK_MSG_ID_GPS_RAW_INT,
    "LOCAL_POSITION_NED": mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
    "SCALED_PRESSURE": mavlink.MAVLINK_MSG_ID_SCALED_PRESSURE,
    "ALTITUDE": mavlink.MAVLINK_MSG_ID_ALTITUDE,
    "DISTANCE_SENSOR": mavlink.MAVLINK_MSG_ID_DISTANCE_SENSOR,
    "HOME_POSITION": mavlink.MAVLINK_MSG_ID_HOME_POSITION,
    "TIMESYNC": mavlink.MAVLINK_MSG_ID_TIMESYNC,
}
STREAM_NAMES = {v: k for k, v in STREAM_IDS.items()}
# One-shot messages MAV_CMD_REQUEST_MESSAGE can ask for besides the streams.
ONE_SHOT = {mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION}

_SENSORS = (
    mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG | mavlink.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | mavlink.MAV_SYS_STATUS_SENSOR_GPS | mavlink.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
    | mavlink.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION | mavlink.MAV_SYS_STATUS_SENSOR_YAW_POSITION
    | mavlink.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL | mavlink.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
    | mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS | mavlink.MAV_SYS_STATUS_AHRS
    | mavlink.MAV_SYS_STATUS_SENSOR_LASER_POSITION | mavlink.MAV_SYS_STATUS_PREARM_CHECK
)

# Earth magnetic field (gauss, NED) for HIGHRES_IMU's magnetometer fields (Zurich-like).
_MAG_NED_G = np.array([0.21, 0.015, 0.43])


@dataclass
class LinkState:
    name: str
    codec: MavCodec
    target_codec: MavCodec
    intervals_s: dict[str, float]            # stream name -> interval (0 = off)
    next_due: dict[str, float] = field(default_factory=dict)
    peer_seen: bool = False
    peers: set[tuple[int, int]] = field(default_factory=set)  # (sysid, compid) heard on this link
    rx_messages: int = 0
    forwarded_in: int = 0
    unknown: int = 0
    control_in: int = 0  # setpoints, mode / arming / land / takeoff commands received on this link (for the status line)


@dataclass(frozen=True)
class ParamDef:
    name: str
    mav_type: int
    get: Callable[[Any], float]
    set: Callable[[Any, float], Any]  # (params, value) -> new params


def _rep(obj: Any, **kw: Any) -> Any:
    return dataclasses.replace(obj, **kw)


def _param_defs(flavour: str) -> list[ParamDef]:
    f32 = mavlink.MAV_PARAM_TYPE_REAL32
    i32 = mavlink.MAV_PARAM_TYPE_INT32
    if flavour == "px4":
        return [
            ParamDef("COM_OF_LOSS_T", f32, lambda p: p.offboard.loss_timeout_s,
                     lambda p, v: _rep(p, offboard=_rep(p.offboard, loss_timeout_s=min(max(v, 0.05), 60.0)))),
            # COM_OBL_RC_ACT: 1 = hold (PX4 "Hold mode"), 2 = land (PX4 numbering 0..6; others -> hold)
            ParamDef("COM_OBL_RC_ACT", i32, lambda p: 2.0 if p.offboard.failsafe == "land" else 1.0,
                     lambda p, v: _rep(p, offboard=_rep(p.offboard, failsafe="land" if int(v) == 2 else "hold"))),
            ParamDef("MPC_LAND_SPEED", f32, lambda p: p.land.speed_mps,
                     lambda p, v: _rep(p, land=_rep(p.land, speed_mps=min(max(v, 0.1), 5.0)))),
            ParamDef("MIS_TAKEOFF_ALT", f32, lambda p: p.takeoff.default_alt_m,
                     lambda p, v: _rep(p, takeoff=_rep(p.takeoff, default_alt_m=min(max(v, 0.5), 100.0)))),
        ]
    i16 = mavlink.MAV_PARAM_TYPE_INT16
    return [
        # ANGLE_MAX (centidegrees): the lean limit of every mode, GUIDED attitude targets included
        ParamDef("ANGLE_MAX", i16, lambda p: float(round(p.hold.max_tilt_deg * 100.0)),
                 lambda p, v: _rep(p, hold=_rep(p.hold, max_tilt_deg=min(max(v / 100.0, 10.0), 80.0)))),
        ParamDef("GUID_OPTIONS", i32, lambda p: float(p.guided.options),
                 lambda p, v: _rep(p, guided=_rep(p.guided, options=int(v) & 0xFFFF))),
        ParamDef("GUID_TIMEOUT", f32, lambda p: p.guided.timeout_s,
                 lambda p, v: _rep(p, guided=_rep(p.guided, timeout_s=min(max(v, 0.1), 30.0)))),
        ParamDef("WPNAV_SPEED_UP", f32, lambda p: p.guided.speed_up_mps * 100.0,
                 lambda p, v: _rep(p, guided=_rep(p.guided, speed_up_mps=min(max(v / 100.0, 0.1), 10.0)))),
        ParamDef("WPNAV_SPEED_DN", f32, lambda p: p.guided.speed_down_mps * 100.0,
                 lambda p, v: _rep(p, guided=_rep(p.guided, speed_down_mps=min(max(v / 100.0, 0.1), 10.0)))),
        ParamDef("LAND_SPEED", f32, lambda p: p.land.speed_mps * 100.0,
                 lambda p, v: _rep(p, land=_rep(p.land, speed_mps=min(max(v / 100.0, 0.1), 5.0)))),
    ]


def _precland_param_defs(flavour: str) -> list[ParamDef]:
    """PLD_* / LTEST_* (PX4) or PLND_* (ArduPilot): one per field of sitl/autopilot/precland_params.py."""
    group = "precland" if flavour == "px4" else "plnd"
    cls = type(getattr(default_params_cls(), group))
    out = []
    for f in dataclasses.fields(cls):
        if f.name == "land_alt_low":
            continue  # LAND_ALT_LOW is in cm on ArduPilot; not settable here
        is_int = f.type in (int, "int")
        lo, hi = f.metadata.get("min"), f.metadata.get("max")

        def get(p: Any, g: str = group, n: str = f.name) -> float:
            return float(getattr(getattr(p, g), n))

        def put(p: Any, v: float, g: str = group, n: str = f.name, i: bool = is_int, lo: Any = lo, hi: Any = hi) -> Any:
            if lo is not None:
                v = max(v, lo)
            if hi is not None:
                v = min(v, hi)
            return _rep(p, **{g: _rep(getattr(p, g), **{n: int(round(v)) if i else float(v)})})

        out.append(ParamDef(f.name.upper(), mavlink.MAV_PARAM_TYPE_INT32 if is_int else mavlink.MAV_PARAM_TYPE_REAL32,
                            get, put))
    return out


def default_params_cls() -> Any:
    from sitl.autopilot.params import AutopilotParams

    return AutopilotParams()


def _i32_as_float(v: int) -> float:
    """PX4 sends INT32 params byte-wise inside the float field."""
    return struct.unpack("<f", struct.pack("<i", int(v)))[0]


def _float_as_i32(f: float) -> int:
    return struct.unpack("<i", struct.pack("<f", float(f)))[0]


class MavlinkFace:
    """Sans-IO MAVLink endpoint + router for one simulated autopilot and its target vehicle."""

    def __init__(
        self,
        autopilot: Autopilot,
        links: tuple[str, ...] = ("api", "gcs"),
        *,
        sysid: int = 1,
        compid: int = COMP_AUTOPILOT,
        target_sysid: int | None = None,
    ) -> None:
        self.ap = autopilot
        self.sysid = sysid
        self.compid = compid
        sc = autopilot.world.scenario
        self.target_sysid = int(target_sysid if target_sysid is not None else getattr(sc, "target_sysid", 2))
        self._range_cfg = sc.sensors.range
        rates = dataclasses.asdict(autopilot.params.streams)
        self.links: dict[str, LinkState] = {}
        for name in links:
            self.links[name] = LinkState(
                name=name,
                codec=MavCodec(sysid, compid),
                target_codec=MavCodec(self.target_sysid, COMP_AUTOPILOT),
                intervals_s={k: (1.0 / v if v > 0 else 0.0) for k, v in rates.items()},
            )
        self._default_intervals = {k: (1.0 / v if v > 0 else 0.0) for k, v in rates.items()}
        self._out: list[tuple[str, bytes]] = []
        self._params = _param_defs(autopilot.flavour) + _precland_param_defs(autopilot.flavour)
        self._timesync_offset_s: dict[tuple[int, int], float] = {}  # peer -> our clock - theirs (PX4 Timesync)
        # World time of the last simulated reboot (console ``reboot``): time_boot_ms / time_usec, TIMESYNC
        # and the camera's capture stamps count from it
        self.boot_offset_s = 0.0
        self.reboots = 0
        self._target_next_hb = 0.0
        self._last_target_gps_t: float | None = None
        self.timesync_answered = 0
        self.commands_handled = 0
        self.setpoint_msgs = 0
        self.landing_targets = 0

    # ================================================================ driver API
    def on_datagram(self, link: str, data: bytes) -> None:
        """One received UDP datagram on ``link``: decode, act, queue replies and forwards."""
        ls = self.links[link]
        for msg in ls.codec.decode_datagram(data):
            ls.rx_messages += 1
            ls.peer_seen = True
            try:
                ls.peers.add((msg.get_srcSystem(), msg.get_srcComponent()))
                self._on_message(ls, msg)
            except Exception:  # noqa: BLE001 - a malformed-but-CRC-valid message must not stop the sim
                ls.codec.stats.count_bad("handler")

    def poll(self) -> list[tuple[str, bytes]]:
        """Datagrams to send since the last poll: (link name, bytes)."""
        out, self._out = self._out, []
        return out

    def tick(self) -> None:
        """Emit everything due at the autopilot's current time (call after each step)."""
        t = self.ap.t_s
        for ls in self.links.values():
            for name, iv in ls.intervals_s.items():
                if iv <= 0.0:
                    continue
                due = ls.next_due.get(name, 0.0)
                if t + 1e-9 >= due:
                    ls.next_due[name] = max(due + iv, t) if due > 0.0 else t + iv
                    self._send_stream(ls, name)
        for ev in self.ap.drain_events():
            self._broadcast(mavlink.MAVLink_statustext_message(ev.severity, ev.text[:50].encode()))
        self._target_tick(t)

    # ================================================================ inbound
    def _on_message(self, ls: LinkState, msg: Any) -> None:
        mtype = msg.get_type()
        tgt = target_of(msg)
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        for_us = tgt is None or (tgt[0] in (0, self.sysid) and tgt[1] in (0, self.compid))
        # router: anything not exclusively ours goes to the other links
        exclusively_ours = tgt is not None and tgt[0] == self.sysid and tgt[1] in (self.compid,)
        if not exclusively_ours and src != (self.sysid, self.compid):
            self._forward(ls, msg)
        if not for_us:
            return
        if src[0] == self.sysid and src[1] == self.compid:
            return  # our own echo
        if mtype.startswith("SET_POSITION_TARGET") or mtype == "SET_ACTUATOR_CONTROL_TARGET":
            ls.control_in += 1  # not flown by this simulator, but a setpoint all the same
        h = self._handlers.get(mtype)
        if h is None:
            if mtype not in _PASSIVE:
                ls.unknown += 1
            return
        h(self, ls, msg)

    def _forward(self, src_link: LinkState, msg: Any) -> None:
        raw = bytes(msg.get_msgbuf())
        for other in self.links.values():
            if other is not src_link and other.peer_seen:
                other.forwarded_in += 1
                self._out.append((other.name, raw))

    # --------------------------------------------------------------- commands
    def _on_command(self, ls: LinkState, msg: Any) -> None:
        self.commands_handled += 1
        cmd = int(msg.command)
        if cmd in _CONTROL_COMMANDS:
            ls.control_in += 1
        p = [msg.param1, msg.param2, msg.param3, msg.param4]
        if msg.get_type() == "COMMAND_INT":
            p += [msg.x, msg.y, msg.z]
        else:
            p += [msg.param5, msg.param6, msg.param7]
        try:
            result = self._do_command(ls, cmd, p)
        except Exception:  # noqa: BLE001
            ls.codec.stats.count_bad("command")
            result = MavResult.FAILED
        ack = mavlink.MAVLink_command_ack_message(
            cmd, int(result), 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
        )
        self._send(ls, ack)

    def _do_command(self, ls: LinkState, cmd: int, p: list[float]) -> MavResult:
        ap = self.ap
        M = mavlink
        if cmd == M.MAV_CMD_COMPONENT_ARM_DISARM:
            if not math.isfinite(p[0]):
                return MavResult.DENIED
            if p[0] >= 0.5:
                return ap.arm(source=ls.name).result
            return ap.disarm(force=int(p[1]) == FORCE_DISARM_MAGIC, source=ls.name).result
        if cmd == M.MAV_CMD_DO_SET_MODE:
            return self._set_mode(int(p[0]) if math.isfinite(p[0]) else 0, p[1], p[2], ls.name).result
        if cmd == M.MAV_CMD_NAV_TAKEOFF:
            alt = p[6]
            if ap.flavour == "px4" and math.isfinite(alt):
                alt = alt - ap.home.alt_m  # PX4: param7 is AMSL
            return ap.takeoff(alt if math.isfinite(alt) else None).result
        if cmd == M.MAV_CMD_NAV_LAND:
            if ap.flavour == "px4" and math.isfinite(p[1]) and int(round(p[1])) in (1, 2):
                # param2 PRECISION_LAND_MODE: 1 opportunistic, 2 required -> navigator precland
                ap.precland_sim().px4_required = int(round(p[1])) == 2
                return ap.request_mode("precland", source=ls.name).result
            return ap.request_mode("land", source=ls.name).result
        if cmd == M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return ap.request_mode("rtl", source=ls.name).result
        if cmd == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            return self._set_interval(ls, p[0], p[1])
        if cmd == M.MAV_CMD_REQUEST_MESSAGE:
            return self._request_message(ls, p[0])
        if cmd == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            self._send(ls, self._autopilot_version())
            return MavResult.ACCEPTED
        if cmd == M.MAV_CMD_GET_HOME_POSITION:
            self._send(ls, self._msg("HOME_POSITION"))
            return MavResult.ACCEPTED
        return MavResult.UNSUPPORTED

    def _set_mode(self, base_mode: int, p2: float, p3: float, source: str):
        ap = self.ap
        if not (base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED):
            from sitl.autopilot.modes import Ack

            return Ack(MavResult.UNSUPPORTED, "only custom modes")
        if not (math.isfinite(p2) and math.isfinite(p3)):
            from sitl.autopilot.modes import Ack

            return Ack(MavResult.DENIED, "bad mode")
        if ap.flavour == "px4":
            number = px4_custom_mode(int(p2) & 0xFF, int(p3) & 0xFF)
        else:
            number = int(p2)
        return ap.request_mode(number, source=source)

    def _set_interval(self, ls: LinkState, msg_id: float, interval_us: float) -> MavResult:
        if not (math.isfinite(msg_id) and math.isfinite(interval_us)):
            return MavResult.DENIED
        name = STREAM_NAMES.get(int(msg_id))
        if name is None:
            return MavResult.UNSUPPORTED
        iv = float(interval_us)
        if iv < 0:
            ls.intervals_s[name] = 0.0
        elif iv == 0:
            ls.intervals_s[name] = self._default_intervals.get(name, 0.0)
        else:
            ls.intervals_s[name] = max(iv * 1e-6, 1e-3)  # at most 1 kHz
        ls.next_due[name] = 0.0
        return MavResult.ACCEPTED

    def _request_message(self, ls: LinkState, msg_id: float) -> MavResult:
        if not math.isfinite(msg_id):
            return MavResult.DENIED
        mid = int(msg_id)
        if mid == mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            self._send(ls, self._autopilot_version())
        elif mid in STREAM_NAMES and mid != mavlink.MAVLINK_MSG_ID_TIMESYNC:
            m = self._msg(STREAM_NAMES[mid])
            if m is None:
                return MavResult.TEMPORARILY_REJECTED
            self._send(ls, m)
        else:
            return MavResult.UNSUPPORTED
        return MavResult.ACCEPTED

    # --------------------------------------------------------------- other inbound
    def _on_set_mode(self, ls: LinkState, msg: Any) -> None:
        ls.control_in += 1
        ap = self.ap
        if msg.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            ack = ap.request_mode(int(msg.custom_mode), source=ls.name)
            res = ack.result
        else:
            res = MavResult.UNSUPPORTED
        # both autopilots answer SET_MODE with a COMMAND_ACK whose command is the message id
        self._send(ls, mavlink.MAVLink_command_ack_message(
            mavlink.MAVLINK_MSG_ID_SET_MODE, int(res), 0, 0, msg.get_srcSystem(), msg.get_srcComponent()))

    def _on_attitude_target(self, ls: LinkState, msg: Any) -> None:
        ls.control_in += 1
        self.setpoint_msgs += 1
        ap = self.ap
        q = [float(c) for c in msg.q]
        tm = int(msg.type_mask)
        R = None
        norm = 1.0
        if not (tm & 128):
            if not all(math.isfinite(c) for c in q):
                ap.reject_setpoint("nan")
                return
            norm = math.sqrt(sum(c * c for c in q))
            if norm < 1e-6:
                ap.reject_setpoint("quaternion_norm")
                return
            R = frames.mavlink_quat_to_R_e_q(q)
        rates_frd = np.array([msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate], dtype=float)
        rates = frames.frd_to_flu(rates_frd)
        ap.on_attitude_target(R, float(msg.thrust), rates, tm, quat_norm=norm)

    def _on_timesync(self, ls: LinkState, msg: Any) -> None:
        now_ns = int(round((self.ap.t_s - self.boot_offset_s) * 1e9))
        if msg.tc1 == 0:  # a request: answer with our time
            self.timesync_answered += 1
            self._send(ls, mavlink.MAVLink_timesync_message(now_ns, int(msg.ts1)))
        elif 0 < msg.ts1 <= now_ns:
            # an answer to our request: PX4's Timesync offset (ours - theirs), for sync_stamp of
            # LANDING_TARGET.time_usec; smoothed as PX4 does (exponential, here a fixed alpha)
            off = ((msg.ts1 + now_ns) / 2.0 - msg.tc1) * 1e-9
            key = (msg.get_srcSystem(), msg.get_srcComponent())
            old = self._timesync_offset_s.get(key)
            self._timesync_offset_s[key] = off if old is None or abs(off - old) > 1.0 else old + 0.3 * (off - old)

    def _on_landing_target(self, ls: LinkState, msg: Any) -> None:
        from sitl.autopilot.precland import decode_landing_target

        lt = decode_landing_target(msg)
        if lt is None:
            ls.codec.stats.count_bad("landing_target")
            return
        off = self._timesync_offset_s.get((msg.get_srcSystem(), msg.get_srcComponent()))
        # PX4 sync_stamp: time_usec + offset once synced, else the arrival time
        t_stamp = lt.time_usec * 1e-6 + off + self.boot_offset_s if off is not None else None  # world time
        self.landing_targets += 1
        self.ap.on_landing_target(lt, self.ap.t_s, t_stamp)

    def _on_param_request_read(self, ls: LinkState, msg: Any) -> None:
        idx = int(msg.param_index)
        pid = msg.param_id if isinstance(msg.param_id, str) else msg.param_id.decode(errors="ignore")
        pid = pid.rstrip("\x00")
        for i, d in enumerate(self._params):
            if (idx >= 0 and i == idx) or (idx < 0 and d.name == pid):
                self._send(ls, self._param_value(i))
                return

    def _on_param_request_list(self, ls: LinkState, msg: Any) -> None:
        for i in range(len(self._params)):
            self._send(ls, self._param_value(i))

    def _on_param_set(self, ls: LinkState, msg: Any) -> None:
        pid = msg.param_id if isinstance(msg.param_id, str) else msg.param_id.decode(errors="ignore")
        pid = pid.rstrip("\x00")
        for i, d in enumerate(self._params):
            if d.name == pid:
                v = float(msg.param_value)
                if d.mav_type == mavlink.MAV_PARAM_TYPE_INT32 and self.ap.flavour == "px4":
                    v = float(_float_as_i32(v))
                if math.isfinite(v):
                    self.ap.set_params(d.set(self.ap.params, v))
                self._send(ls, self._param_value(i))  # the answer is the value now in force
                return

    def _param_value(self, i: int) -> Any:
        d = self._params[i]
        v = float(d.get(self.ap.params))
        if d.mav_type == mavlink.MAV_PARAM_TYPE_INT32 and self.ap.flavour == "px4":
            v = _i32_as_float(int(v))
        return mavlink.MAVLink_param_value_message(d.name.encode(), v, d.mav_type, len(self._params), i)

    _handlers: dict[str, Callable[["MavlinkFace", LinkState, Any], None]] = {}

    # ================================================================ outbound
    def _send(self, ls: LinkState, msg: Any) -> None:
        if msg is not None:
            self._out.append((ls.name, ls.codec.encode(msg)))

    def _broadcast(self, msg: Any) -> None:
        for ls in self.links.values():
            self._send(ls, msg)

    def _send_stream(self, ls: LinkState, name: str) -> None:
        if name == "TIMESYNC":
            self._send(ls, mavlink.MAVLink_timesync_message(0, int(round((self.ap.t_s - self.boot_offset_s) * 1e9))))
            return
        self._send(ls, self._msg(name))

    def _target_tick(self, t: float) -> None:
        """The target vehicle: its own HEARTBEAT (1 Hz) and its GPS as GLOBAL_POSITION_INT."""
        msgs = []
        if t + 1e-9 >= self._target_next_hb:
            self._target_next_hb = t + 1.0
            motion = getattr(self.ap.world.scenario.target, "motion", "stationary")
            mtype = mavlink.MAV_TYPE_SURFACE_BOAT if motion == "ship" else mavlink.MAV_TYPE_GROUND_ROVER
            msgs.append(mavlink.MAVLink_heartbeat_message(
                mtype, mavlink.MAV_AUTOPILOT_GENERIC, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 0,
                mavlink.MAV_STATE_ACTIVE, 3))
        r = self.ap.latest.get("TargetGpsReading")
        if r is not None and r.t_s != self._last_target_gps_t:
            self._last_target_gps_t = r.t_s
            lat, lon, alt = self.ap.origin.to_geodetic(r.p_e_m)
            v_ned = frames.enu_to_ned(r.v_e_mps)
            hdg = math.degrees(math.atan2(v_ned[1], v_ned[0])) % 360.0 if math.hypot(v_ned[0], v_ned[1]) > 0.2 else None
            msgs.append(mavlink.MAVLink_global_position_int_message(
                self._boot_ms(r.t_s), int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1000)),
                int(round((alt - self.ap.origin.alt_m) * 1000)), _cm(v_ned[0]), _cm(v_ned[1]), _cm(v_ned[2]),
                65535 if hdg is None else int(round(hdg * 100)) % 36000))
        for m in msgs:
            for ls in self.links.values():
                self._out.append((ls.name, ls.target_codec.encode(m)))

    # ---------------------------------------------------------------- message builders
    def _msg(self, name: str) -> Any:
        b = getattr(self, "_m_" + name.lower(), None)
        return b() if b is not None else None

    def heartbeat_fields(self) -> tuple[int, int, int, int]:
        """(autopilot, base_mode, custom_mode, system_status) as sent."""
        ap = self.ap
        base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
        b = ap.behaviour
        if b in (Behaviour.HOLD, Behaviour.LAND, Behaviour.TAKEOFF, Behaviour.RTL):
            base |= mavlink.MAV_MODE_FLAG_AUTO_ENABLED if ap.flavour == "px4" and b != Behaviour.HOLD else 0
        if b in (Behaviour.OFFBOARD, Behaviour.GUIDED, Behaviour.GUIDED_NOGPS):
            base |= mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
        if ap.armed:
            base |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        status = mavlink.MAV_STATE_ACTIVE if ap.armed else mavlink.MAV_STATE_STANDBY
        if not ap.nav_est.valid:
            status = mavlink.MAV_STATE_BOOT
        autopilot = mavlink.MAV_AUTOPILOT_PX4 if ap.flavour == "px4" else mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
        return autopilot, base, ap.mode.number, status

    def _m_heartbeat(self) -> Any:
        autopilot, base, custom, status = self.heartbeat_fields()
        return mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_QUADROTOR, autopilot, base, custom, status, 3)

    def _m_sys_status(self) -> Any:
        ap = self.ap
        health = _SENSORS if ap.nav_est.valid else _SENSORS & ~(mavlink.MAV_SYS_STATUS_SENSOR_GPS | mavlink.MAV_SYS_STATUS_PREARM_CHECK)
        bad = sum(ls.codec.stats.bad_data for ls in self.links.values())
        return mavlink.MAVLink_sys_status_message(
            _SENSORS, _SENSORS, health, 250, 16000, 800, 80, 0, min(bad, 65535),
            min(ap.counters.setpoints_rejected, 65535), 0, 0, 0)

    def _m_extended_sys_state(self) -> Any:
        ls = self.ap.landed_state
        return mavlink.MAVLink_extended_sys_state_message(mavlink.MAV_VTOL_STATE_UNDEFINED, ls)

    def _att_ned(self) -> tuple[list[float], tuple[float, float, float], np.ndarray, Any]:
        """(q wxyz, (roll, pitch, yaw), body rates FRD, R_ned_frd) of the estimate, converted once per step."""
        t = self.ap.t_s
        if self._att_cache_t != t or self._att_cache is None:
            n = self.ap.nav
            R = frames.R_enu_flu_to_R_ned_frd(n.R_e_q)
            yaw, pitch, roll = R.as_euler("ZYX")
            self._att_cache = (frames.rotation_to_quat_wxyz(R), (float(roll), float(pitch), float(yaw)),
                               frames.flu_to_frd(n.rates_q_radps), R)
            self._att_cache_t = t
        return self._att_cache

    _att_cache_t: float = -1.0
    _att_cache: Any = None

    def _m_highres_imu(self) -> Any:
        r = self.ap.latest.get("ImuReading")
        if r is None:
            return None
        acc = frames.flu_to_frd(r.accel_q_mps2)
        gyr = frames.flu_to_frd(r.gyro_q_radps)
        R_ned_frd = self._att_ned()[3]
        mag = R_ned_frd.as_matrix().T @ _MAG_NED_G
        baro = self.ap.latest.get("BaroReading")
        p_hpa = baro.pressure_pa / 100.0 if baro is not None else 0.0
        temp = baro.temperature_c if baro is not None else 20.0
        alt = (baro.alt_m + self.ap.origin.alt_m) if baro is not None else 0.0
        return mavlink.MAVLink_highres_imu_message(
            self._boot_us(r.t_s), float(acc[0]), float(acc[1]), float(acc[2]), float(gyr[0]), float(gyr[1]), float(gyr[2]),
            float(mag[0]), float(mag[1]), float(mag[2]), p_hpa, 0.0, alt, temp, 0x1FFF)

    def _m_attitude(self) -> Any:
        _, (roll, pitch, yaw), w, _ = self._att_ned()
        return mavlink.MAVLink_attitude_message(self._boot_ms(self.ap.nav.t_s), roll, pitch, yaw,
                                                float(w[0]), float(w[1]), float(w[2]))

    def _m_attitude_quaternion(self) -> Any:
        q, _, w, _ = self._att_ned()
        return mavlink.MAVLink_attitude_quaternion_message(self._boot_ms(self.ap.nav.t_s), q[0], q[1], q[2], q[3],
                                                           float(w[0]), float(w[1]), float(w[2]), [0.0] * 4)

    def _m_global_position_int(self) -> Any:
        ap = self.ap
        n = ap.nav
        if not n.position_valid:
            return None
        lat, lon, alt = ap.origin.to_geodetic(n.p_e_m)
        v = frames.enu_to_ned(n.v_e_mps)
        hdg = (math.degrees(frames.yaw_enu_to_ned(n.yaw_rad)) % 360.0)
        rel = float(n.p_e_m[2] - ap.home_e_m[2])
        return mavlink.MAVLink_global_position_int_message(
            self._boot_ms(n.t_s), int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1000)),
            int(round(rel * 1000)), _cm(v[0]), _cm(v[1]), _cm(v[2]), int(round(hdg * 100)) % 36000)

    def _m_gps_raw_int(self) -> Any:
        r = self.ap.latest.get("GpsReading")
        if r is None:
            return mavlink.MAVLink_gps_raw_int_message(0, mavlink.GPS_FIX_TYPE_NO_FIX, 0, 0, 0, 65535, 65535, 65535,
                                                       65535, 0)
        lat, lon, alt = self.ap.origin.to_geodetic(r.p_e_m)
        v = r.v_e_mps
        gs = math.hypot(v[0], v[1])
        cog = (math.degrees(math.atan2(v[0], v[1])) % 360.0) if gs > 0.2 else None
        return mavlink.MAVLink_gps_raw_int_message(
            self._boot_us(r.t_s), mavlink.GPS_FIX_TYPE_3D_FIX, int(round(lat * 1e7)), int(round(lon * 1e7)),
            int(round(alt * 1000)), 80, 120, int(round(gs * 100)), 65535 if cog is None else int(round(cog * 100)) % 36000,
            12, int(round(alt * 1000)), 1500, 2500, 300, 0, 0)

    def _m_local_position_ned(self) -> Any:
        n = self.ap.nav
        if not n.position_valid:
            return None
        p = frames.enu_to_ned(n.p_e_m)
        v = frames.enu_to_ned(n.v_e_mps)
        return mavlink.MAVLink_local_position_ned_message(self._boot_ms(n.t_s), float(p[0]), float(p[1]), float(p[2]),
                                                          float(v[0]), float(v[1]), float(v[2]))

    def _m_scaled_pressure(self) -> Any:
        b = self.ap.latest.get("BaroReading")
        if b is None:
            return None
        return mavlink.MAVLink_scaled_pressure_message(self._boot_ms(b.t_s), b.pressure_pa / 100.0, 0.0,
                                                       int(round(b.temperature_c * 100)))

    def _m_altitude(self) -> Any:
        ap = self.ap
        b = ap.latest.get("BaroReading")
        n = ap.nav
        r = ap.latest.get("RangeReading")
        clear = float(r.distance_m) if (r is not None and r.distance_m is not None) else -1.0
        z = float(n.p_e_m[2])
        mono = float(b.alt_m) if b is not None else z
        terrain = (z - clear) if clear >= 0 else float("nan")
        return mavlink.MAVLink_altitude_message(self._boot_us(ap.t_s), mono, z + ap.origin.alt_m, z,
                                                z - float(ap.home_e_m[2]), terrain, clear)

    def _m_distance_sensor(self) -> Any:
        r = self.ap.latest.get("RangeReading")
        if r is None:
            return None
        cfg = self._range_cfg
        mn, mx = int(round(cfg.min_m * 100)), int(round(cfg.max_m * 100))
        if r.distance_m is None:
            cur, quality = mx + 1, 0  # PX4: out of range reads > max
        else:
            cur, quality = int(round(r.distance_m * 100)), 100
        return mavlink.MAVLink_distance_sensor_message(
            self._boot_ms(r.t_s), mn, mx, max(0, min(cur, 65535)), mavlink.MAV_DISTANCE_SENSOR_ULTRASOUND, 0,
            mavlink.MAV_SENSOR_ROTATION_PITCH_270, 255, 0.0, 0.0, [0.0] * 4, quality)

    def _m_home_position(self) -> Any:
        ap = self.ap
        if not ap.home_set:
            return None
        h = ap.home
        p = frames.enu_to_ned(ap.home_e_m)
        return mavlink.MAVLink_home_position_message(
            int(round(h.lat_deg * 1e7)), int(round(h.lon_deg * 1e7)), int(round(h.alt_m * 1000)),
            float(p[0]), float(p[1]), float(p[2]), [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, self._boot_us(ap.t_s))

    def _autopilot_version(self) -> Any:
        M = mavlink
        caps = (M.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | M.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
                | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED)
        if self.ap.flavour == "px4":
            sw = (1 << 24) | (14 << 16) | (0 << 8) | 255  # 1.14.0 release
        else:
            sw = (4 << 24) | (5 << 16) | (0 << 8) | 255  # Copter 4.5.0
        return M.MAVLink_autopilot_version_message(caps, sw, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0x26AC, 0x11,
                                                   0x5157, [0] * 18)

    # ================================================================ status / console
    def counters(self) -> dict[str, int]:
        """Bad-input counters for the status line and tests."""
        bad = sum(ls.codec.stats.bad_data for ls in self.links.values())
        unknown = sum(ls.unknown for ls in self.links.values())
        rx = sum(ls.codec.stats.datagrams for ls in self.links.values())
        return {"rx_datagrams": rx, "bad_frames": bad, "unknown_msgs": unknown,
                "bad_setpoints": self.ap.counters.setpoints_rejected}

    def status_line(self) -> str:
        ap = self.ap
        n = ap.nav
        c = self.counters()
        peers = ",".join(f"{ls.name}:{'+'.join(f'{s}.{c_}' for s, c_ in sorted(ls.peers)) or '-'}"
                         for ls in self.links.values())
        return (f"t={ap.t_s:7.1f}s {ap.flavour} mode={ap.mode.name} {'ARMED' if ap.armed else 'disarmed'} "
                f"{'landed' if ap.landed else 'air'} alt={float(n.p_e_m[2] - ap.home_e_m[2]):6.2f}m "
                f"sp={ap.setpoint_rate_hz():4.1f}Hz rx={c['rx_datagrams']} bad(frames={c['bad_frames']} sp={c['bad_setpoints']} "
                f"unknown={c['unknown_msgs']}) peers={peers} landing_target={self.landing_targets} "
                + (f"precland={ap._precland_sim.state_name()} " if ap._precland_sim is not None else "") +
                "control_in=" + ",".join(f"{ls.name}:{ls.control_in}" for ls in self.links.values()))

    def _boot_ms(self, t_s: float) -> int:
        return _ms(max(0.0, t_s - self.boot_offset_s))

    def _boot_us(self, t_s: float) -> int:
        return _us(max(0.0, t_s - self.boot_offset_s))

    def reboot(self) -> str:
        """The autopilot restarts (console ``reboot``): its boot clock starts again at 0 (time_boot_ms,
        time_usec, TIMESYNC, the camera stamps), its TIMESYNC peers are forgotten and it comes up in
        its hold mode.  The vehicle keeps flying: what is tested is the companion's clocks, not the
        fall a real reboot in the air would be."""
        ap = self.ap
        self.boot_offset_s = float(ap.t_s)
        self.reboots += 1
        self._timesync_offset_s.clear()
        from sitl.autopilot.modes import hold_mode

        ap._enter(hold_mode(ap.flavour), "reboot")
        ap._say("Rebooted: time_boot_ms restarts", 4)
        return f"reboot: boot clock restarted at world t={ap.t_s:.3f} s, mode {ap.mode.name}"

    def console_command(self, line: str) -> str:
        """The sitl console: ``mode NAME`` (a pilot switch), ``arm``, ``disarm [force]``, ``land``,
        ``takeoff [ALT]``, ``rc_loss [rtl|land]`` (the RC failsafe takes over), ``reboot`` (the boot clock restarts), ``status``, ``modes``.  Returns the reply text."""
        words = line.strip().split()
        if not words:
            return ""
        ap = self.ap
        cmd = words[0].lower()
        if cmd == "mode" and len(words) >= 2:
            ack = ap.pilot_mode(words[1])
            return f"mode {words[1]}: {ack.result.name} {ack.text}"
        if cmd in ("loiter", "hold", "land", "rtl", "offboard", "guided", "guided_nogps", "posctl"):
            ack = ap.pilot_mode(cmd)
            return f"mode {cmd}: {ack.result.name} {ack.text}"
        if cmd == "reboot":
            return self.reboot()
        if cmd == "rc_loss":
            ack = ap.rc_failsafe(words[1].lower() if len(words) > 1 else "rtl")
            return f"rc_loss: {ack.result.name} {ack.text}"
        if cmd == "arm":
            ack = ap.arm(source="pilot")
            return f"arm: {ack.result.name} {ack.text}"
        if cmd == "disarm":
            ack = ap.disarm(force=len(words) > 1 and words[1] == "force", source="pilot")
            return f"disarm: {ack.result.name} {ack.text}"
        if cmd == "takeoff":
            alt = float(words[1]) if len(words) > 1 else None
            ack = ap.takeoff(alt)
            return f"takeoff: {ack.result.name} {ack.text}"
        if cmd == "status":
            return self.status_line()
        if cmd == "modes":
            return " ".join(m.name for m in modes_of(ap.flavour) if m.behaviour != Behaviour.UNSUPPORTED)
        return f"unknown console command {words[0]!r} (mode NAME | arm | disarm [force] | takeoff [ALT] | rc_loss [rtl|land] | reboot | status | modes)"


# Commands that fly the vehicle (counted per link in LinkState.control_in).
_CONTROL_COMMANDS = {mavlink.MAV_CMD_COMPONENT_ARM_DISARM, mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_CMD_NAV_TAKEOFF,
                     mavlink.MAV_CMD_NAV_LAND, mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH, mavlink.MAV_CMD_DO_REPOSITION}

# Messages we receive and route but do not act on (not counted as unknown).
_PASSIVE = {"HEARTBEAT", "STATUSTEXT", "NAMED_VALUE_FLOAT", "DEBUG_VECT", "COMMAND_ACK", "PARAM_VALUE",
            "SYSTEM_TIME", "PING", "GLOBAL_POSITION_INT", "ATTITUDE", "ATTITUDE_QUATERNION"}

MavlinkFace._handlers = {
    "COMMAND_LONG": MavlinkFace._on_command,
    "COMMAND_INT": MavlinkFace._on_command,
    "SET_MODE": MavlinkFace._on_set_mode,
    "SET_ATTITUDE_TARGET": MavlinkFace._on_attitude_target,
    "TIMESYNC": MavlinkFace._on_timesync,
    "PARAM_REQUEST_READ": MavlinkFace._on_param_request_read,
    "PARAM_REQUEST_LIST": MavlinkFace._on_param_request_list,
    "PARAM_SET": MavlinkFace._on_param_set,
    "LANDING_TARGET": MavlinkFace._on_landing_target,
}


def _ms(t_s: float) -> int:
    return int(round(t_s * 1000.0)) & 0xFFFFFFFF


def _us(t_s: float) -> int:
    return int(round(t_s * 1e6))


def _cm(v: float) -> int:
    return max(-32768, min(32767, int(round(float(v) * 100.0))))
