"""The sans-IO simulated autopilot: modes, arming, offboard / guided rules, own flying.

One :class:`Autopilot` owns one :class:`sitl.world.World`.  ``step(dt)`` steps
the World, feeds the autopilot's estimator with the sensor readings (never
ground truth), runs the land detector, the failsafes and the active mode's
controller, and hands the World an attitude + thrust command.  Both drivers
use exactly this: the MAVLink face (``sitl.mavlink_face``) is a thin layer
that turns messages into these method calls, and the lockstep harness calls
them directly.

Rules modelled (PX4 flavour):
- SET_ATTITUDE_TARGET counts only while setpoints stream at >= ``offboard.min_rate_hz``
  (2 Hz); switching to OFFBOARD without such a stream is DENIED; in OFFBOARD,
  no setpoint for ``offboard.loss_timeout_s`` (COM_OF_LOSS_T) -> failsafe to
  hold or land (``offboard.failsafe``); a pilot mode change takes control away.
ArduPilot flavour:
- GUIDED / GUIDED_NOGPS accept attitude targets; thrust is a climb rate
  (0.5 = hold, 0..1 -> -WPNAV_SPEED_DN..+WPNAV_SPEED_UP) unless GUID_OPTIONS
  bit 3 makes it thrust; no target for GUID_TIMEOUT -> level, climb rate 0
  (as ArduPilot's ModeGuided::angle_control_run), staying in the mode.
Both: hold (AUTO.LOITER / LOITER) on the own estimate, AUTO.LAND / LAND straight
down, takeoff, auto-disarm after landing, airborne scenarios start armed in hold.

How the estimate's error reaches the physics: the World's attitude controller
tracks true attitude, but a real autopilot steers its *estimate* to the
target.  So the target handed to the World is ``delta^T R_target`` with
``delta = R_est R_true^T``: the vehicle really ends up tilted / yawed by the
estimator's error, as on a vehicle.  Only this mapping reads truth.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from scipy.spatial.transform import Rotation

from companion.frames import GeoRef

from .control import PositionController, Quat, cos_tilt, level_attitude
from .modes import Ack, Behaviour, ModeDef, MavResult, find_mode, hold_mode, land_mode, mode_by_number
from .lean import clip_lean
from .nav import NavEstimator, NavState, _qexp, _qmul, _qmul_unit
from .params import AutopilotParams, Flavour, default_params

# SET_ATTITUDE_TARGET type_mask bits (ATTITUDE_TARGET_TYPEMASK)
TM_ROLL_RATE_IGNORE = 1
TM_PITCH_RATE_IGNORE = 2
TM_YAW_RATE_IGNORE = 4
TM_THRUST_BODY_SET = 32
TM_THROTTLE_IGNORE = 64
TM_ATTITUDE_IGNORE = 128

GUID_OPTIONS_THRUST_AS_THRUST = 1 << 3

# MAV_LANDED_STATE
LANDED_UNDEFINED, LANDED_ON_GROUND, LANDED_IN_AIR, LANDED_TAKEOFF, LANDED_LANDING = 0, 1, 2, 3, 4


@dataclass(frozen=True, eq=False)
class AttitudeTarget:
    """A validated external attitude setpoint (ENU / FLU)."""

    t_s: float
    R_e_q: Rotation | None            # None when the attitude is ignored
    body_rates_q_radps: np.ndarray | None  # (3,) when rates are used
    thrust: float | None              # None when thrust is ignored
    yaw_rate_radps: float | None      # yaw-rate feed-forward with an attitude


@dataclass(frozen=True)
class StatusEvent:
    """Something a real autopilot would say in a STATUSTEXT."""

    t_s: float
    severity: int  # MAV_SEVERITY: 2 critical, 4 warning, 6 info
    text: str


@dataclass
class Counters:
    setpoints_ok: int = 0
    setpoints_rejected: int = 0
    by_reason: dict[str, int] = field(default_factory=dict)
    failsafes: int = 0

    def reject(self, reason: str) -> None:
        self.setpoints_rejected += 1
        self.by_reason[reason] = self.by_reason.get(reason, 0) + 1


class Autopilot:
    """A PX4-like or ArduPilot-like autopilot flying one :class:`World`, sans IO."""

    def __init__(self, world: Any, flavour: Flavour = "px4", params: AutopilotParams | None = None) -> None:
        if flavour not in ("px4", "ardupilot"):
            raise ValueError(f"unknown autopilot flavour {flavour!r} (expected 'px4' or 'ardupilot')")
        self.world = world
        self.flavour: Flavour = flavour
        self.params = params if params is not None else default_params(flavour)
        sc = world.scenario
        self.origin = GeoRef(sc.origin_lat_deg, sc.origin_lon_deg, sc.origin_alt_m)
        self.nav_est = NavEstimator(self.params.nav, self.origin)
        self.hover_thrust = float(world.hover_thrust_norm)
        self.pos_ctl = PositionController(self.params.hold, self.hover_thrust)
        self.counters = Counters()
        self.events: deque[StatusEvent] = deque(maxlen=200)
        self.latest: dict[str, Any] = {}  # newest reading per sensor type name (for the MAVLink face)
        self.t_s = float(world.t_s)
        self.boot_t_s = self.t_s

        airborne = getattr(getattr(sc, "start", None), "mode", "ground") == "airborne"
        self.armed = airborne
        self.landed = not airborne
        self.mode: ModeDef = hold_mode(flavour)
        self.mode_source = "boot"
        self.home_e_m: np.ndarray = np.array([float(c) for c in sc.start.p_e_m[:2]] + [0.0]) \
            if hasattr(sc, "start") else np.zeros(3)
        self.home_set = airborne  # airborne start: home is the ground below the start point
        self.nav_est.level_start = airborne

        self._sp_times: deque[float] = deque()
        self._recent_sp: deque[float] = deque(maxlen=4)  # distinct times of the last accepted setpoints
        self._target: AttitudeTarget | None = None
        self._target_q: Quat | None = None  # external target (w, x, y, z), integrated in rates mode
        self._guided_angle = False  # ArduPilot GUIDED: attitude targets took over position hold
        self._hold_xy: np.ndarray | None = None
        self._hold_z: float | None = None
        self._hold_yaw: float | None = None
        self._takeoff_z: float | None = None
        self._rtl_landing = False
        self._land_cand_since: float | None = None
        self._landed_since: float | None = self.t_s if not airborne else None
        self._armed_since: float | None = self.t_s if airborne else None
        self._flown_since_arm = airborne
        self._ctl_accum = 0.0
        self._cmd_q: Quat = level_attitude(math.radians(getattr(sc.start, "yaw_deg", 90.0)))
        self._cmd_thrust = self.hover_thrust if airborne else 0.0
        self._nav_cache: NavState | None = None
        self._precland_sim: Any = None  # sitl/autopilot/precland.py, made on the first LANDING_TARGET / precland mode
        if airborne:
            self._command_world()
        else:
            world.command_motors_off()

    # ================================================================ stepping
    def step(self, dt_s: float) -> list[Any]:
        """Advance the World by ``dt_s`` (split into control periods); returns its sensor readings."""
        if not (dt_s > 0.0) or not math.isfinite(dt_s):
            return []
        h_max = 1.0 / self.params.control_rate_hz
        n = max(1, int(math.ceil(dt_s / h_max - 1e-9)))
        h = dt_s / n
        out: list[Any] = []
        for _ in range(n):
            readings = self.world.step(h)
            for r in readings:
                self._ingest(r)
            out.extend(readings)
            self.t_s = float(self.world.t_s)
            self._nav_cache = None
            self._tick(h)
        return out

    def _ingest(self, r: Any) -> None:
        kind = type(r).__name__
        self.latest[kind] = r
        est = self.nav_est
        if kind == "ImuReading":
            est.on_imu(r.t_s, r.accel_q_mps2, r.gyro_q_radps)
        elif kind == "MagReading":
            est.on_mag(r.t_s, r.yaw_enu_rad)
        elif kind == "GpsReading":
            est.on_gps(r.t_s, r.p_e_m, getattr(r, "v_e_mps", None))
        elif kind == "BaroReading":
            est.on_baro(r.t_s, r.alt_m)

    # ================================================================ queries
    @property
    def nav(self) -> NavState:
        """The autopilot's current estimate (what ATTITUDE / LOCAL_POSITION_NED report)."""
        if self._nav_cache is None:
            self._nav_cache = self.nav_est.state()
        return self._nav_cache

    @property
    def behaviour(self) -> Behaviour:
        return self.mode.behaviour

    @property
    def home(self) -> GeoRef:
        lat, lon, alt = self.origin.to_geodetic(self.home_e_m)
        return GeoRef(lat, lon, alt)

    @property
    def landed_state(self) -> int:
        if not self.nav_est.valid:
            return LANDED_UNDEFINED
        if self.landed:
            return LANDED_ON_GROUND
        if self.behaviour == Behaviour.TAKEOFF:
            return LANDED_TAKEOFF
        if self.behaviour in (Behaviour.LAND, Behaviour.PRECLAND) or (self.behaviour == Behaviour.RTL and self._rtl_landing):
            return LANDED_LANDING
        return LANDED_IN_AIR

    def setpoint_rate_hz(self) -> float:
        """Valid setpoints received during the last second."""
        self._prune_sp()
        return float(len(self._sp_times))

    @property
    def last_setpoint_t_s(self) -> float | None:
        """Time of the last accepted external setpoint (None before the first)."""
        return self._target.t_s if self._target is not None else None

    def setpoint_stream_ok(self) -> bool:
        """True while setpoints stream at >= ``offboard.min_rate_hz`` (PX4's offboard signal).

        The last setpoint must be younger than one period (0.5 s at 2 Hz) and the
        stream's recent rate (median of its last three intervals within 3 s) at least
        the minimum.  A single fresh setpoint counts, as on PX4: MAVSDK sends one and
        switches at once; the loss failsafe guards the rest.
        """
        if not self._recent_sp:
            return False
        period = 1.05 / self.params.offboard.min_rate_hz
        last = self._recent_sp[-1]
        if self.t_s - last > period:
            return False
        ts = [t for t in self._recent_sp if t >= last - 3.0]
        gaps = sorted(b - a for a, b in zip(ts, ts[1:]))
        return not gaps or gaps[len(gaps) // 2] <= period

    def _prune_sp(self) -> None:
        while self._sp_times and self._sp_times[0] <= self.t_s - 1.0:
            self._sp_times.popleft()

    def drain_events(self) -> list[StatusEvent]:
        out = list(self.events)
        self.events.clear()
        return out

    def _say(self, text: str, severity: int = 6) -> None:
        self.events.append(StatusEvent(self.t_s, severity, text))

    # ================================================================ commands
    def request_mode(self, mode: str | int | ModeDef, source: str = "companion") -> Ack:
        """Switch mode (a name / alias, a flavour mode number, or a ModeDef), under the flavour's rules."""
        if isinstance(mode, ModeDef):
            m: ModeDef | None = mode
        elif isinstance(mode, (int, np.integer)):
            m = mode_by_number(self.flavour, int(mode))
        else:
            m = find_mode(self.flavour, str(mode))
        if m is None:
            return Ack(MavResult.UNSUPPORTED, f"unknown mode {mode!r}")
        if m.behaviour == Behaviour.UNSUPPORTED:
            return Ack(MavResult.DENIED, f"{m.name} not available in sitl (needs RC)")
        if m == self.mode:
            return Ack(MavResult.ACCEPTED, f"already in {m.name}")
        b = m.behaviour
        if b in (Behaviour.HOLD, Behaviour.GUIDED, Behaviour.RTL, Behaviour.TAKEOFF, Behaviour.PRECLAND) and not self.nav_est.valid:
            return Ack(MavResult.DENIED, f"{m.name}: no position estimate")
        if b == Behaviour.OFFBOARD and not self.setpoint_stream_ok():
            return Ack(MavResult.DENIED, "OFFBOARD: no setpoint stream "
                                         f"(need >= {self.params.offboard.min_rate_hz:g} Hz)")
        if b == Behaviour.TAKEOFF and not self.armed:
            return Ack(MavResult.DENIED, "takeoff: disarmed")
        self._enter(m, source)
        return Ack(MavResult.ACCEPTED, m.name)

    def pilot_mode(self, mode: str | int) -> Ack:
        """A pilot (RC switch / sitl console) changes mode: control is taken from the companion."""
        ack = self.request_mode(mode, source="pilot")
        if ack:
            self._say(f"Pilot: mode {self.mode.name}", 4)
        return ack

    def rc_failsafe(self, action: str = "rtl") -> Ack:
        """The RC link is lost (sitl console ``rc_loss rtl|land``): the autopilot's RC failsafe
        (PX4 NAV_RCL_ACT / COM_RCL_ACT_T, ArduPilot FS_THR_ENABLE) switches to RTL or LAND on its
        own, whatever flew before (offboard / guided included).  Only while armed and airborne, as
        on a vehicle (a landed one just stays).  The mode is entered with source "failsafe"."""
        if action not in ("rtl", "land"):
            return Ack(MavResult.UNSUPPORTED, f"rc_loss: action {action!r} (expected rtl or land)")
        if not self.armed or self.landed:
            return Ack(MavResult.DENIED, "rc_loss: not flying")
        m = find_mode(self.flavour, action)
        assert m is not None
        if m.behaviour == Behaviour.RTL and not self.nav_est.valid:
            m = land_mode(self.flavour)
        self.counters.failsafes += 1
        self._say(f"Failsafe: RC lost, {m.name}", 2)
        self._enter(m, "failsafe")
        return Ack(MavResult.ACCEPTED, m.name)

    def arm(self, source: str = "companion") -> Ack:
        if self.armed:
            return Ack(MavResult.ACCEPTED, "already armed")
        if not self.nav_est.valid:
            return Ack(MavResult.TEMPORARILY_REJECTED, "Arming denied: estimator not ready")
        b = self.behaviour
        if b in (Behaviour.LAND, Behaviour.RTL, Behaviour.PRECLAND):
            return Ack(MavResult.DENIED, f"Arming denied: not armable in {self.mode.name}")
        if b == Behaviour.OFFBOARD and not self.setpoint_stream_ok():
            return Ack(MavResult.DENIED, "Arming denied: offboard setpoints not streaming")
        self.armed = True
        self._armed_since = self.t_s
        self._flown_since_arm = not self.landed
        self.pos_ctl.reset()
        if self.landed:
            self.home_e_m = self.nav.p_e_m.copy()
            self.home_set = True
        self._say("Armed", 6)
        return Ack(MavResult.ACCEPTED, "armed")

    def disarm(self, force: bool = False, source: str = "companion") -> Ack:
        if not self.armed:
            return Ack(MavResult.ACCEPTED, "already disarmed")
        if not self.landed and not force:
            return Ack(MavResult.DENIED, "Disarming denied: not landed")
        self._disarm("forced" if force and not self.landed else source)
        return Ack(MavResult.ACCEPTED, "disarmed")

    def _disarm(self, why: str) -> None:
        self.armed = False
        self._armed_since = None
        self.world.command_motors_off()
        self._cmd_thrust = 0.0
        self._say(f"Disarmed ({why})", 6)

    def takeoff(self, alt_rel_m: float | None = None) -> Ack:
        """MAV_CMD_NAV_TAKEOFF: climb to ``alt_rel_m`` above home (None / NaN: the default)."""
        if not self.armed:
            return Ack(MavResult.DENIED, "Takeoff denied: disarmed")
        if not self.nav_est.valid:
            return Ack(MavResult.TEMPORARILY_REJECTED, "Takeoff denied: estimator not ready")
        if alt_rel_m is None or not math.isfinite(alt_rel_m):
            alt_rel_m = self.params.takeoff.default_alt_m
        if not (0.3 <= alt_rel_m <= 500.0):
            return Ack(MavResult.DENIED, f"Takeoff denied: altitude {alt_rel_m:g} m out of range")
        if self.flavour == "ardupilot":
            if self.behaviour != Behaviour.GUIDED:
                return Ack(MavResult.DENIED, "Takeoff denied: not in GUIDED")
            if not self.landed:
                return Ack(MavResult.FAILED, "Takeoff denied: already flying")
            self._takeoff_z = float(self.home_e_m[2]) + alt_rel_m
            self._guided_angle = False
            self._capture_hold()
            return Ack(MavResult.ACCEPTED, "takeoff")
        m = find_mode(self.flavour, "takeoff")
        assert m is not None
        self._enter(m, "companion", force_reenter=True)
        self._takeoff_z = float(self.home_e_m[2]) + alt_rel_m
        return Ack(MavResult.ACCEPTED, "takeoff")

    # ---------------------------------------------------------------- precision landing (issue 15)
    def precland_sim(self) -> Any:
        """The autopilot's own precision landing (PX4 LTE + precland / ArduPilot AC_PrecLand)."""
        if self._precland_sim is None:
            from .precland import PrecLandSim

            self._precland_sim = PrecLandSim(self)
        return self._precland_sim

    def on_landing_target(self, lt: Any, t_rx_s: float | None = None, t_stamp_s: float | None = None) -> None:
        """A LANDING_TARGET (companion.landing_target.LandingTarget), arrived at ``t_rx_s`` (default now);
        ``t_stamp_s``: its time_usec mapped to our clock (PX4 sync_stamp), None = unknown."""
        self.precland_sim().on_landing_target(lt, self.t_s if t_rx_s is None else t_rx_s, t_stamp_s)

    def reposition(self, x_e_m: float, y_e_m: float, z_e_m: float | None = None) -> Ack:
        """A GCS "go here" in a hold mode (PX4 MAV_CMD_DO_REPOSITION, ArduPilot GUIDED goto): the hold point moves."""
        if self.behaviour not in (Behaviour.HOLD, Behaviour.GUIDED) or self._guided_angle or not self.armed:
            return Ack(MavResult.DENIED, f"reposition: not in a hold mode ({self.mode.name})")
        if not (math.isfinite(x_e_m) and math.isfinite(y_e_m)):
            return Ack(MavResult.DENIED, "reposition: bad position")
        self._hold_xy = np.array([float(x_e_m), float(y_e_m)])
        if z_e_m is not None and math.isfinite(z_e_m):
            self._hold_z = float(z_e_m)
        return Ack(MavResult.ACCEPTED, "reposition")

    def _precland_flies(self, b: Behaviour) -> bool:
        if b == Behaviour.PRECLAND:
            return True
        return b == Behaviour.LAND and self.flavour == "ardupilot" and bool(self.params.plnd.plnd_enabled) \
            and self.params.plnd.plnd_type == 1

    def set_params(self, params: AutopilotParams) -> None:
        """Replace the parameters at run time (PARAM_SET); the flavour cannot change."""
        if params.flavour != self.flavour:
            raise ValueError(f"params are for {params.flavour!r}, autopilot is {self.flavour!r}")
        self.params = params
        if params.hold != self.pos_ctl.p:
            ctl = PositionController(params.hold, self.hover_thrust)
            ctl.ix, ctl.iy, ctl.iz = self.pos_ctl.ix, self.pos_ctl.iy, self.pos_ctl.iz
            self.pos_ctl = ctl

    # ---------------------------------------------------------------- setpoints
    def on_attitude_target(
        self,
        R_e_q: Rotation | None,
        thrust: float | None,
        body_rates_q_radps: np.ndarray | None = None,
        type_mask: int = TM_ROLL_RATE_IGNORE | TM_PITCH_RATE_IGNORE | TM_YAW_RATE_IGNORE,
        *,
        quat_norm: float = 1.0,
    ) -> bool:
        """An external attitude setpoint (SET_ATTITUDE_TARGET), ENU / FLU.

        ``quat_norm`` is the norm of the quaternion as received (a Rotation is
        always unit): a non-unit quaternion is rejected, as are NaN / inf
        fields, thrust outside 0..1 and a message that ignores both attitude and
        rates.  Rejections are counted by reason; the return says if it was used.
        """
        use_att = not (type_mask & TM_ATTITUDE_IGNORE)
        use_rates = not (type_mask & (TM_ROLL_RATE_IGNORE | TM_PITCH_RATE_IGNORE))
        use_yaw_rate = not (type_mask & TM_YAW_RATE_IGNORE)
        use_thrust = not (type_mask & TM_THROTTLE_IGNORE)
        c = self.counters
        rates = None
        q_xyzw: tuple[float, float, float, float] | None = None
        if use_att:
            if R_e_q is None or not math.isfinite(quat_norm):
                c.reject("nan")
                return False
            if abs(quat_norm - 1.0) > self.params.offboard.quat_norm_tol:
                c.reject("quaternion_norm")
                return False
            qx, qy, qz, qw = R_e_q.as_quat().tolist()  # once: read again below for the target
            if not math.isfinite(qx + qy + qz + qw):  # any NaN / inf makes the sum non-finite
                c.reject("nan")
                return False
            q_xyzw = (qx, qy, qz, qw)
        if use_rates or use_yaw_rate:
            if body_rates_q_radps is None:
                c.reject("nan")
                return False
            rates = np.asarray(body_rates_q_radps, dtype=float).reshape(3)
            if not np.all(np.isfinite(rates)):
                c.reject("nan")
                return False
            if np.any(np.abs(rates) > 20.0):
                c.reject("rate_range")
                return False
        if not use_att and not use_rates:
            c.reject("nothing_to_track")
            return False
        th: float | None = None
        if use_thrust:
            if thrust is None or not math.isfinite(thrust):
                c.reject("nan")
                return False
            if not (0.0 <= thrust <= 1.0):
                c.reject("thrust_range")
                return False
            th = float(thrust)
        elif self._target is not None:
            th = self._target.thrust
        c.setpoints_ok += 1
        self._sp_times.append(self.t_s)
        self._prune_sp()
        if not self._recent_sp or self.t_s > self._recent_sp[-1]:
            self._recent_sp.append(self.t_s)
        self._target = AttitudeTarget(
            t_s=self.t_s,
            R_e_q=R_e_q if use_att else None,
            body_rates_q_radps=rates if (use_rates and not use_att) else None,
            thrust=th,
            yaw_rate_radps=float(rates[2]) if (use_att and use_yaw_rate and rates is not None) else None,
        )
        if q_xyzw is not None:
            x, y, z, w = q_xyzw
            self._target_q = (w, x, y, z)
        elif self._target_q is None or not self._external_in_control():
            # rates only: integrate from the attitude the vehicle has when they take effect
            self._target_q = self.nav_est.q
        if self.flavour == "ardupilot" and self.behaviour == Behaviour.GUIDED:
            self._guided_angle = True
        return True

    def _external_in_control(self) -> bool:
        b = self.behaviour
        return b in (Behaviour.OFFBOARD, Behaviour.GUIDED_NOGPS) or (b == Behaviour.GUIDED and self._guided_angle)

    def reject_setpoint(self, reason: str) -> None:
        """For the MAVLink face: a setpoint that could not even be decoded (NaN quaternion ...)."""
        self.counters.reject(reason)

    # ================================================================ internals
    def _enter(self, m: ModeDef, source: str, force_reenter: bool = False) -> None:
        if m == self.mode and not force_reenter:
            return
        prev = self.mode
        self.mode = m
        self.mode_source = source
        self._rtl_landing = False
        self._guided_angle = False
        self.pos_ctl.reset_xy()
        if m.behaviour in (Behaviour.HOLD, Behaviour.LAND, Behaviour.GUIDED, Behaviour.TAKEOFF, Behaviour.RTL,
                           Behaviour.PRECLAND):
            self._capture_hold()
        if self._precland_flies(m.behaviour):
            self.precland_sim().on_mode_enter(m.behaviour == Behaviour.PRECLAND)
        if m.behaviour == Behaviour.OFFBOARD and (self._target is None or self._target.R_e_q is None):
            self._target_q = self.nav_est.q
        if m.behaviour == Behaviour.GUIDED_NOGPS:
            # ArduPilot angle_control_start: level at the current heading, climb rate 0
            self._target = None
            self._target_q = level_attitude(self.nav_est.yaw())
        if prev.behaviour != m.behaviour:
            self._say(f"Mode {m.name} ({source})", 6)

    def _capture_hold(self) -> None:
        n = self.nav_est
        bt = self.params.hold.brake_time_s
        self._hold_xy = np.array([n.pos[0] + n.vel[0] * bt, n.pos[1] + n.vel[1] * bt])
        vz = n.vel[2]
        self._hold_z = n.pos[2] + max(min(vz * bt, 2.0), -2.0)
        self._hold_yaw = n.yaw()

    def _tick(self, dt: float) -> None:
        est = self.nav_est
        if not self.home_set and est.valid and self.landed:
            self.home_e_m = est.state().p_e_m.copy()
            self.home_set = True
        if self.landed and not self.armed and est.vertical_valid:
            self._ground_z = est.pos[2]  # on the ground, disarmed: track the baro's drift
        self._land_detector(dt)
        if self._precland_sim is not None:
            self._precland_sim.tick(dt)
        self._failsafes()
        if not self.armed:
            return
        self._control(dt)
        self._command_world()

    def _land_detector(self, dt: float) -> None:
        est = self.nav_est
        if not est.vertical_valid:
            return
        lp = self.params.land
        vz = est.vel[2]
        if self.landed:
            if self.armed and self._cmd_thrust > lp.detect_thrust_frac * self.hover_thrust and (
                vz > lp.detect_vz_mps or est.pos[2] - self._ground_z > 0.5
            ):
                self.landed = False
                self._landed_since = None
                self._flown_since_arm = True
                self._land_cand_since = None
            return
        thrust_low = (not self.armed) or self._cmd_thrust < lp.detect_thrust_frac * self.hover_thrust
        if thrust_low and abs(vz) < lp.detect_vz_mps:
            if self._land_cand_since is None:
                self._land_cand_since = self.t_s
            elif self.t_s - self._land_cand_since >= lp.detect_time_s:
                self.landed = True
                self._landed_since = self.t_s
                self._ground_z = est.pos[2]
                self._land_cand_since = None
                self._say("Landing detected", 6)
        else:
            self._land_cand_since = None

    _ground_z = 0.0

    def _failsafes(self) -> None:
        lp = self.params.land
        if self.armed and self.landed:
            if self._flown_since_arm and self._landed_since is not None:
                if self.t_s - self._landed_since >= lp.disarm_after_land_s:
                    self._disarm("landed")
                    return
            elif self._armed_since is not None and self.t_s - self._armed_since >= lp.disarm_preflight_s:
                self._disarm("no takeoff")
                return
        b = self.behaviour
        if not self.armed:
            return  # a disarmed vehicle has nothing to fail safe
        if b == Behaviour.OFFBOARD:
            last = self._sp_times[-1] if self._sp_times else (self._target.t_s if self._target else -1e9)
            if self.t_s - last > self.params.offboard.loss_timeout_s:
                self.counters.failsafes += 1
                act = self.params.offboard.failsafe
                m = hold_mode(self.flavour) if act == "hold" else land_mode(self.flavour)
                if m.behaviour == Behaviour.HOLD and not self.nav_est.valid:
                    m = land_mode(self.flavour)
                self._say(f"Failsafe: offboard setpoints lost, {m.name}", 2)
                self._enter(m, "failsafe")
        elif self.flavour == "ardupilot" and b in (Behaviour.GUIDED, Behaviour.GUIDED_NOGPS):
            t = self._target
            if t is not None and self.t_s - t.t_s > self.params.guided.timeout_s:
                # GUID_TIMEOUT: level, climb rate 0 (angle mode stays; position hold does not come back)
                self._target = None
                self._target_q = level_attitude(self.nav_est.yaw())
                self._say("Guided: attitude target timed out, levelling", 4)

    # ---------------------------------------------------------------- control
    def _control(self, dt: float) -> None:
        est = self.nav_est
        b = self.behaviour
        ctl = self.pos_ctl
        if not est.valid:
            # no estimate yet (first milliseconds): keep the start attitude, hover thrust
            self._cmd_thrust = self.hover_thrust if not self.landed else self.params.land.idle_thrust
            return
        p = est.pos
        yaw = est.yaw()
        if b == Behaviour.OFFBOARD:
            self._external_attitude(dt, thrust_is_climb=False)
            return
        if b == Behaviour.GUIDED_NOGPS or (b == Behaviour.GUIDED and self._guided_angle):
            opts = self.params.guided.options
            # No target (GUID_TIMEOUT ran out, or none since the mode was entered): climb rate 0
            # even with GUID_OPTIONS bit 3, as Copter, which drops use_thrust then (and re-initialises
            # its vertical velocity controller; this one keeps its state); holding the last thrust
            # would drop the vehicle.
            as_thrust = bool(opts & GUID_OPTIONS_THRUST_AS_THRUST) and self._target is not None
            self._external_attitude(dt, thrust_is_climb=not as_thrust)
            return
        # --- the autopilot's own position-controlled modes
        if self._hold_xy is None or self._hold_z is None or self._hold_yaw is None:
            self._capture_hold()
        assert self._hold_xy is not None and self._hold_z is not None and self._hold_yaw is not None
        taking_off = (b == Behaviour.TAKEOFF) or (b == Behaviour.GUIDED and self._takeoff_z is not None)
        if self.landed and not taking_off and b != Behaviour.RTL:
            self._idle_on_ground(yaw)
            return
        xy_sp: tuple[float, float] = (float(self._hold_xy[0]), float(self._hold_xy[1]))
        v_ff: tuple[float, float] = (0.0, 0.0)
        if taking_off:
            assert self._takeoff_z is not None
            vz_sp = min(ctl.z_to_vz(self._takeoff_z, p[2]), self.params.takeoff.climb_mps)
            if abs(self._takeoff_z - p[2]) < self.params.takeoff.reached_m:
                target_z = self._takeoff_z
                self._takeoff_z = None
                self._say("Takeoff complete", 6)
                if b == Behaviour.TAKEOFF:
                    self._enter(hold_mode(self.flavour), "auto")
                # Hold the takeoff altitude itself, not where "reached" (within reached_m, still
                # climbing) fired: entering hold captures the braking point, which would otherwise
                # leave the vehicle ~reached_m short of the altitude asked for.
                self._hold_z = target_z
        elif self._precland_flies(b):
            # the autopilot's own precision landing on LANDING_TARGET (sitl/autopilot/precland.py)
            xy_sp, vz_pl, z_pl, v_ff = self.precland_sim().control(dt)
            vz_sp = vz_pl if vz_pl is not None else ctl.z_to_vz(float(z_pl), p[2])
        elif b == Behaviour.LAND:
            vz_sp = -self.params.land.speed_mps
        elif b == Behaviour.RTL:
            xy_sp = (float(self.home_e_m[0]), float(self.home_e_m[1]))
            dist = math.hypot(xy_sp[0] - p[0], xy_sp[1] - p[1])
            if self._rtl_landing or dist < 1.0:
                self._rtl_landing = True
                if self.landed:
                    self._idle_on_ground(yaw)
                    return
                vz_sp = -self.params.land.speed_mps
            else:
                vz_sp = ctl.z_to_vz(self._hold_z, p[2])
        else:
            vz_sp = ctl.z_to_vz(self._hold_z, p[2])
        q, thrust = ctl.update(dt, p, est.vel, self._hold_yaw, xy_sp=xy_sp, vz_sp=vz_sp, v_ff_xy=v_ff)
        self._cmd_q, self._cmd_thrust = q, thrust
        self._cmd_yaw_rate = None

    def _idle_on_ground(self, yaw: float) -> None:
        self._cmd_q = level_attitude(yaw)
        self._cmd_thrust = self.params.land.idle_thrust
        self._cmd_yaw_rate = None
        self.pos_ctl.reset()
        self._capture_hold()

    def _external_attitude(self, dt: float, thrust_is_climb: bool) -> None:
        est = self.nav_est
        t = self._target
        if self._target_q is None:
            self._target_q = level_attitude(est.yaw())
        if t is not None and t.body_rates_q_radps is not None:
            # rates mode: integrate the target attitude with the commanded body rates
            w = t.body_rates_q_radps
            self._target_q = _qmul_unit(self._target_q, _qexp(float(w[0]), float(w[1]), float(w[2]), dt))
        q = self._target_q
        if self.flavour == "ardupilot" and (t is None or t.body_rates_q_radps is None):
            # Copter clips the lean of an attitude target to ANGLE_MAX (sitl/autopilot/lean.py)
            q = clip_lean(q, math.radians(self.params.hold.max_tilt_deg))
        self._cmd_q = q
        self._cmd_yaw_rate = t.yaw_rate_radps if t is not None else None
        if thrust_is_climb:
            if t is None or t.thrust is None:
                climb = 0.0
            else:
                g = self.params.guided
                th = t.thrust
                if th >= 0.5:
                    climb = (th - 0.5) * 2.0 * g.speed_up_mps
                else:
                    climb = -(0.5 - th) * 2.0 * g.speed_down_mps
            self._cmd_thrust = self.pos_ctl.thrust_for_climb(dt, climb, est.vel[2], cos_tilt(q))
        else:
            if t is None or t.thrust is None:
                # OFFBOARD entered by rates without thrust: keep what we had
                self._cmd_thrust = self._cmd_thrust
            else:
                self._cmd_thrust = t.thrust

    _cmd_yaw_rate: float | None = None

    def _command_world(self) -> None:
        """Hand the World the target, mapped through the estimator's error (see module doc)."""
        q_t = self._cmd_q
        if self.nav_est.attitude_valid:
            q_true = self._true_q()
            if q_true is not None:
                w, x, y, z = self.nav_est.q
                q_t = _qmul_unit(q_true, _qmul((w, -x, -y, -z), q_t))
        fast = getattr(self.world, "command_attitude_q", None)
        if fast is not None:  # sitl.world.World: plain quaternion, no scipy on the hot path
            fast(q_t, float(self._cmd_thrust), self._cmd_yaw_rate)
            return
        w, x, y, z = q_t
        self.world.command_attitude(Rotation.from_quat([x, y, z, w]), float(self._cmd_thrust), self._cmd_yaw_rate)

    def _true_q(self) -> Quat | None:
        body = getattr(self.world, "body", None)
        q = getattr(body, "q", None)  # sitl.world.World keeps (w, x, y, z) here: cheap
        if q is not None and len(q) == 4:
            return (float(q[0]), float(q[1]), float(q[2]), float(q[3]))
        try:
            x, y, z, w = self.world.truth().R_e_q.as_quat()
        except AttributeError:
            return None
        return (float(w), float(x), float(y), float(z))
