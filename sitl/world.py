"""The lockstep World: quadrotor + attitude controller + sensors + wind + target, in simulated time.

No sockets, no threads, no wall clock: a driver calls ``step(dt)`` and gets the
sensor readings that became due.  Deterministic for a seed: every random
component draws from its own child stream of ``SeedSequence(seed)``, keyed by
the component's name, so e.g. changing the IMU rate does not change the wind.

API (stable; others code against it)::

    w = World(scenario, seed)                       # or World(load_scenario("thesis"), 1)
    w.t_s, w.scenario, w.vehicle, w.hover_thrust_norm, w.touchdown, w.geo
    w.command_attitude(R_e_q_target, thrust_norm, yaw_rate_radps=None)
    w.command_attitude_q((w, x, y, z), thrust_norm, yaw_rate_radps=None)   # same, no scipy (fast)
    w.command_motors_off()
    readings = w.step(dt_s)                         # list[SensorReading], time-ordered
    w.truth() -> TruthState
    w.kinematics() -> (p_e_m, v_e_mps, q_e_q_wxyz, pad_p_e_m, pad_v_e_mps)   # those truth() fields only (fast)
    w.camera_pose(R_q_c, p_q_c_m, t_s=None) -> (R_e_c, p_e_c_m)   # interpolated in the last ~2.5 s
    w.pad_pose(t_s=None) -> (R_e_m, p_e_m)          # exact at any t >= 0 (closed-form target motion)
    w.vehicle_pose(t_s=None) -> (R_e_q, p_e_m)      # as camera_pose with an identity extrinsic
    w.vehicle_yaw(t_s=None) -> yaw_rad              # its heading, no scipy Rotation built (fast)
    w.set_initial_state(p_e_m, v_e_mps=..., R_e_q=..., motors_on=...)
    w.rng(name) -> numpy Generator                  # an independent seeded stream for other components
    w.start_truth_log(path, rate_hz=50.0); w.close()
    w.armed, w.on_ground, w.contact                 # motors commanded on; in contact; "ground"/"pad"/None
    w.expired                                       # t_s >= scenario.duration_s

Time: ``t_s`` advances in whole physics steps (1 / physics_rate_hz); a
``step(dt)`` that is not a multiple carries the remainder to the next call.
"""

from __future__ import annotations

import functools
import math
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from companion.frames import GeoRef
from config.loader import to_dict
from sitl.attitude_control import AttitudeController
from sitl.fast_rotation import rotation_from_quat_wxyz
from sitl.scenario import Scenario
from sitl.sensors import Barometer, Gps, Imu, Magnetometer, Rangefinder, SensorReading
from sitl.target import TargetMotion, TargetState
from sitl.touchdown import TouchdownResult, deck_rect, make_touchdown, surface_below
from sitl.truth_log import TruthLog
from sitl.vehicle import RigidBody, VehicleParams, load_vehicle, scaled_vehicle, quat_mul, quat_to_matrix, quat_yaw
from sitl.wind import WindField

HISTORY_S = 2.5
_AIRBORNE_CLEARANCE_M = 0.05  # feet this far above the surface = airborne (arms the touchdown record)


@dataclass(frozen=True, eq=False)
class TruthState:
    """Ground truth at ``t_s`` (ENU / FLU, SI).  Never given to the companion.

    ``R_e_q`` and ``R_e_m`` are scipy Rotations built on first access (they
    are slow to build; the quaternions ``q_e_q_wxyz`` / ``q_e_m_wxyz`` are free).
    """

    t_s: float
    p_e_m: np.ndarray
    v_e_mps: np.ndarray
    a_e_mps2: np.ndarray
    q_e_q_wxyz: np.ndarray  # (4,) vehicle attitude, body Q -> E
    omega_q_radps: np.ndarray
    wind_e_mps: np.ndarray
    target_p_e_m: np.ndarray  # target reference point (waterline / wheels)
    target_v_e_mps: np.ndarray
    q_e_m_wxyz: np.ndarray  # (4,) deck / pad attitude, M -> E
    pad_p_e_m: np.ndarray  # pad centre
    pad_v_e_mps: np.ndarray
    on_ground: bool  # feet in contact with the ground or the deck
    contact: str | None  # "ground", "pad" or None
    armed: bool  # motors commanded on
    rotor_thrust_n: np.ndarray  # (4,)
    height_above_surface_m: float  # feet above whatever is below
    # sensor biases behind the latest readings: gps_e_m, target_gps_e_m, baro_m, mag_rad, gyro_q_radps
    biases: dict = field(default_factory=dict)

    @functools.cached_property
    def R_e_q(self) -> Rotation:
        return _rotation_from_q(self.q_e_q_wxyz)

    @functools.cached_property
    def R_e_m(self) -> Rotation:
        return _rotation_from_q(self.q_e_m_wxyz)


def _q_from_rotation(R: Rotation) -> tuple[float, float, float, float]:
    x, y, z, w = R.as_quat()
    return (float(w), float(x), float(y), float(z))


def _rotation_from_q(q: list[float] | tuple[float, ...] | np.ndarray) -> Rotation:
    return rotation_from_quat_wxyz(q[0], q[1], q[2], q[3])  # = Rotation.from_quat([x, y, z, w]), cheaper


# how long the touchdown's deceleration lasts in the accelerometer (gear and feet compressing)
_IMPACT_S = 0.04


class World:
    """One simulated world; see the module docstring for the API."""

    def __init__(self, scenario: Scenario, seed: int, vehicle: VehicleParams | None = None) -> None:
        self.scenario = scenario
        self.seed = int(seed)
        vs = scenario.vehicle_scale
        self.vehicle: VehicleParams = vehicle if vehicle is not None else scaled_vehicle(
            load_vehicle(scenario.vehicle), vs.mass, vs.drag, vs.attitude_tau)
        sc = scenario
        self._g = sc.gravity_mps2
        self.hover_thrust_norm: float = self.vehicle.hover_thrust_norm(self._g)
        self.geo = GeoRef(sc.origin_lat_deg, sc.origin_lon_deg, sc.origin_alt_m)
        self._rate = sc.physics_rate_hz
        self._h = 1.0 / self._rate
        self._k = 0
        self._t_req = 0.0

        self.body = RigidBody(self.vehicle, self._g)
        self._alpha_m = self.body.motor_alpha(self._h)
        self.ctl = AttitudeController(self.vehicle)
        self._n_att = sc.substeps(sc.attitude_rate_hz)
        self._h_att = self._h * self._n_att
        self._fc: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)

        self.wind = WindField(sc.wind, self._rate, self.rng("wind"))
        self._shear = sc.wind.shear_z0_m is not None
        self._wind_now = self.wind.at(0)
        self.target = TargetMotion(sc.target, self.rng("target_motion"))
        tc = sc.target
        self._deck = deck_rect(tc.deck_m if tc.deck_m is not None else 0.5 * tc.deck_size_m)
        reach = max(abs(c) for c in self._deck) * math.sqrt(2.0)
        self._deck_top_max = (tc.p0_e_m[2] + tc.deck_height_m + tc.heave_amp_m
                              + reach * math.sin(math.radians(max(tc.roll_amp_deg, tc.pitch_amp_deg))) + 0.01)
        self._gear = self.vehicle.gear_height_m
        # feet above this (and no contact): nothing to check but the airborne flag (see _contact_update)
        self._air_fast = max(self._deck_top_max, _AIRBORNE_CLEARANCE_M)

        s = sc.sensors
        self.imu = Imu(s.imu, self.rng("imu"))
        self.mag = Magnetometer(s.mag, self.rng("mag"))
        self.gps = Gps(s.gps, self.rng("gps"), sc.gps_glitch)
        self.baro = Barometer(s.baro, sc.origin_alt_m, self.rng("baro"))
        self.rangefinder = Rangefinder(s.range, self.rng("range"))
        self.target_gps = Gps(sc.target.gps, self.rng("target_gps"))
        self._n_imu = sc.substeps(s.imu.rate_hz)
        self._n_mag = sc.substeps(s.mag.rate_hz)
        self._n_gps = sc.substeps(s.gps.rate_hz)
        self._gps_delay = s.gps.delay_s
        self._n_baro = sc.substeps(s.baro.rate_hz)
        self._baro_airspeed = s.baro.airspeed_error_coeff > 0.0
        self._n_range = sc.substeps(s.range.rate_hz)
        self._n_tgps = sc.substeps(sc.target.gps.rate_hz)

        d = sc.disturbance
        self._dist_on = d.force_sigma_n > 0 or d.torque_sigma_nm > 0
        self._dist_rng = self.rng("disturbance")
        self._dist_sigma = np.array([d.force_sigma_n] * 3 + [d.torque_sigma_nm] * 3)
        self._dist_buf: list[tuple[float, ...]] = []
        self._dist_k0 = 0

        n_hist = int(HISTORY_S * self._rate) + 2
        # ring buffer of (t, p(3), q(4), v(3)) tuples, one per physics step: a tuple costs a
        # fraction of a numpy row write, and only the few rows a pose query reads become arrays
        self._hist: list[tuple[float, ...]] = [(0.0,) * 11] * n_hist
        self._hist_len = n_hist
        self._hist_n = 0  # samples written in total

        self.touchdown: TouchdownResult | None = None
        self.truth_log: TruthLog | None = None
        self.contact: str | None = None
        self._contact_rel: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)  # pad frame x, y, z, yaw
        # The touchdown impact in the accelerometer: contact stops the body within one step (velocity
        # snapped to the surface's), and the IMU samples of the next _IMPACT_S read the deceleration
        # dv / _IMPACT_S on top of the normal force (gear and feet stop a multicopter in tens of ms) --
        # the spike a real IMU shows, and what lets an autopilot's velocity estimate stop at contact
        # instead of coasting on at the descent rate.
        self._impact_a_e: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self._impact_until_s = -math.inf
        self._been_airborne = False

        st = sc.start
        yaw = math.radians(st.yaw_deg)
        R0 = Rotation.from_euler("z", yaw)
        if st.mode == "airborne":
            self.set_initial_state(np.array(st.p_e_m), np.array(st.v_e_mps), R0, motors_on=True)
        else:
            self.set_initial_state(np.array([st.p_e_m[0], st.p_e_m[1], 0.0]), np.zeros(3), R0, motors_on=False)

    # ------------------------------------------------------------------ setup
    def rng(self, name: str) -> np.random.Generator:
        """An independent generator for component ``name``, fixed by (seed, name) alone."""
        key = zlib.crc32(name.encode("utf-8"))
        return np.random.default_rng(np.random.SeedSequence(self.seed, spawn_key=(key,)))

    def set_initial_state(self, p_e_m: np.ndarray, v_e_mps: np.ndarray | None = None,
                          R_e_q: Rotation | None = None, omega_q_radps: np.ndarray | None = None,
                          motors_on: bool | None = None) -> None:
        """Place the vehicle.  A z at or below the surface puts it resting on it (ground or deck).

        ``motors_on=True`` spins the rotors at hover thrust and holds the given
        attitude (an airborne start); ``False`` stops them; None leaves them.
        """
        b = self.body
        p = [float(c) for c in np.asarray(p_e_m, dtype=float).reshape(3)]
        v = [0.0, 0.0, 0.0] if v_e_mps is None else [float(c) for c in np.asarray(v_e_mps, dtype=float).reshape(3)]
        w = [0.0, 0.0, 0.0] if omega_q_radps is None else [float(c) for c in np.asarray(omega_q_radps, dtype=float).reshape(3)]
        if not all(math.isfinite(c) for c in p + v + w):
            raise ValueError(f"set_initial_state: non-finite state p={p} v={v} omega={w}")
        b.p[:] = p
        b.v[:] = v
        q = (1.0, 0.0, 0.0, 0.0) if R_e_q is None else _q_from_rotation(R_e_q)
        b.q[:] = list(q)
        b.w[:] = w
        if motors_on is True:
            self.ctl.set_target(q, self.hover_thrust_norm)
            f = self.vehicle.thrust_n(self.hover_thrust_norm) / 4.0
            b.f[:] = [f, f, f, f]
            self._fc = (f, f, f, f)
        elif motors_on is False:
            self.ctl.set_motors_off()
            b.f[:] = [0.0, 0.0, 0.0, 0.0]
            self._fc = (0.0, 0.0, 0.0, 0.0)
        t = self.t_s
        surf, on_deck, _ = self._surface(b.p[0], b.p[1], t)
        gear = self.vehicle.gear_height_m
        if b.p[2] - gear <= surf + 1e-9:
            self._enter_contact(on_deck, t, surf, record=False)
            self._been_airborne = False
        else:
            self.contact = None
            self._been_airborne = b.p[2] - gear > surf + _AIRBORNE_CLEARANCE_M
        b.a[:] = [0.0, 0.0, 0.0] if self.contact else [0.0, 0.0, 0.0 if motors_on else -self._g]
        self._store_history()

    def start_truth_log(self, path: str | Path, rate_hz: float = 50.0) -> TruthLog:
        """Write ground truth to ``path`` (JSON lines) from now on; see sitl/truth_log.py."""
        self.close()
        self.truth_log = TruthLog(path, rate_hz, header={"scenario": to_dict(self.scenario), "seed": self.seed,
                                                         "vehicle": to_dict(self.vehicle)})
        self.truth_log.record(self.truth())
        return self.truth_log

    def close(self) -> None:
        if self.truth_log is not None:
            self.truth_log.close()

    # --------------------------------------------------------------- commands
    def command_attitude(self, R_e_q_target: Rotation, thrust_norm: float, yaw_rate_radps: float | None = None) -> None:
        """Attitude + normalized collective thrust (0..1) for the attitude controller to track.

        Non-finite values are ignored (the previous target stays); thrust is clipped to 0..1.
        """
        if not isinstance(R_e_q_target, Rotation):
            raise TypeError(f"command_attitude: R_e_q_target must be a scipy Rotation, got {type(R_e_q_target).__name__}")
        q = _q_from_rotation(R_e_q_target)
        self.ctl.set_target(q, float(thrust_norm), yaw_rate_radps)

    def command_attitude_q(self, q_e_q_wxyz: tuple[float, float, float, float] | list[float],
                           thrust_norm: float, yaw_rate_radps: float | None = None) -> None:
        """As :meth:`command_attitude` with a plain quaternion (w, x, y, z), body Q -> E.

        The fast path for drivers that command at every control step (building a
        scipy Rotation costs tens of microseconds).  Non-unit input is normalised;
        zero / non-finite input is ignored.
        """
        if len(q_e_q_wxyz) != 4:
            raise ValueError(f"command_attitude_q: expected a quaternion (w, x, y, z), got {len(q_e_q_wxyz)} values")
        w, x, y, z = q_e_q_wxyz
        self.ctl.set_target((float(w), float(x), float(y), float(z)), float(thrust_norm), yaw_rate_radps)

    def command_motors_off(self) -> None:
        self.ctl.set_motors_off()
        self._fc = (0.0, 0.0, 0.0, 0.0)

    @property
    def expired(self) -> bool:
        """Simulated time has reached the scenario's ``duration_s`` (drivers decide what to do)."""
        return self.t_s >= self.scenario.duration_s - 1e-9

    @property
    def armed(self) -> bool:
        return self.ctl.motors_on

    @property
    def on_ground(self) -> bool:
        return self.contact is not None

    @property
    def t_s(self) -> float:
        return self._k * self._h

    def feet_clearance_m(self) -> float:
        """Truth: the feet's height above the surface under the CG now (deck or ground); 0 in contact."""
        if self.contact is not None:
            return 0.0
        b = self.body
        surf, _, _ = self._surface(b.p[0], b.p[1], self.t_s)
        return max(0.0, b.p[2] - self.vehicle.gear_height_m - surf)

    # ------------------------------------------------------------------ step
    def step(self, dt_s: float) -> list[SensorReading]:
        """Advance ``dt_s`` of simulated time; the readings due in (t, t + dt], time-ordered."""
        if not (dt_s >= 0.0 and math.isfinite(dt_s)):
            raise ValueError(f"World.step: dt_s must be a finite number >= 0, got {dt_s!r}")
        self._t_req += dt_s
        k_end = int(math.floor(self._t_req * self._rate + 1e-6))
        out: list[SensorReading] = []
        while self._k < k_end:
            self._substep(out)
        return out

    def _disturbance(self, k: int) -> tuple[float, ...]:
        i = k - self._dist_k0
        if i >= len(self._dist_buf):
            self._dist_k0 = k
            i = 0
            blk = self._dist_rng.standard_normal((1024, 6)) * self._dist_sigma
            self._dist_buf = [tuple(r) for r in blk.tolist()]
        return self._dist_buf[i]

    def _substep(self, out: list[SensorReading]) -> None:
        k = self._k
        b = self.body
        if k % self._n_att == 0:
            self._fc = self.ctl.update(b.q, b.w, self._h_att, self.contact is not None)
        wind = self.wind.at_height(k, b.p[2]) if self._shear else self.wind.at(k)
        self._wind_now = wind
        if self._dist_on:
            # this step's draw straight from the block when it is there (_disturbance refills);
            # positional arguments: a star-call costs more than the indexing
            i = k - self._dist_k0
            buf = self._dist_buf
            d = buf[i] if i < len(buf) else self._disturbance(k)
            b.step(self._h, self._alpha_m, self._fc, wind, d[0], d[1], d[2], d[3], d[4], d[5])
        else:
            b.step(self._h, self._alpha_m, self._fc, wind)
        k += 1
        self._k = k
        t = k * self._h
        p = b.p
        if self.contact is None and p[2] - self._gear > self._air_fast:
            self._been_airborne = True  # far above any surface: what _contact_update would do
        else:
            self._contact_update(t)
            if self.contact is None and t < self._impact_until_s:
                # lifted off again inside the impact's _IMPACT_S (a vehicle levelled by the deck with its
                # thrust now straight up): the deck still stopped it, so the IMU must still feel that
                self._add_impact_sf(quat_to_matrix(b.q))
        # history row (as _store_history; t always advances here, so no same-instant case)
        q = b.q
        v = b.v
        self._hist[self._hist_n % self._hist_len] = (t, p[0], p[1], p[2], q[0], q[1], q[2], q[3], v[0], v[1], v[2])
        self._hist_n += 1
        if k % self._n_imu == 0:
            out.append(self.imu.sample(t, b.sf_q, b.w))
        if k % self._n_mag == 0:
            out.append(self.mag.sample(t, quat_yaw(b.q)))
        if k % self._n_baro == 0:
            if self._baro_airspeed:
                ae, an, au = wind[0] - b.v[0], wind[1] - b.v[1], wind[2] - b.v[2]
                out.append(self.baro.sample(t, b.p[2], math.sqrt(ae * ae + an * an + au * au)))
            else:
                out.append(self.baro.sample(t, b.p[2]))
        if k % self._n_range == 0:
            out.append(self.rangefinder.sample(t, self._range_truth(t)))
        if k % self._n_gps == 0:
            if self._gps_delay > 0.0:
                # the fix describes where the vehicle was delay_s ago (receiver latency)
                n_buf = self._hist_len
                tm = max(t - self._gps_delay, self._hist[(self._hist_n - min(self._hist_n, n_buf)) % n_buf][0])
                pd, vd = self._pos_vel_at(tm)
                out.append(self.gps.sample(t, pd, vd))
            else:
                out.append(self.gps.sample(t, np.array(b.p), np.array(b.v)))
        if k % self._n_tgps == 0:
            ts = self.target.state(t)
            out.append(self.target_gps.sample_target(t, ts.pad_p_e_m, ts.pad_v_e_mps))
        if self.truth_log is not None and self.truth_log.due(t):
            self.truth_log.record(self.truth())

    # --------------------------------------------------------------- contact
    def _surface(self, x: float, y: float, t: float) -> tuple[float, bool, tuple[float, float]]:
        """Surface height under (x, y): the deck if over it, else the ground."""
        return surface_below(x, y, self.target.state(t), self._deck)

    def _enter_contact(self, on_deck: bool, t: float, surf: float, record: bool) -> None:
        b = self.body
        ts = self.target.state(t)
        if record and self._been_airborne and self.touchdown is None:
            R = np.array(quat_to_matrix(b.q))
            _, _, pad_xy = surface_below(b.p[0], b.p[1], ts, self._deck)
            self.touchdown = make_touchdown(t, np.array(b.p), np.array(b.v), R, ts, on_deck, pad_xy)
            if self.truth_log is not None:
                self.truth_log.touchdown(self.touchdown)
        self.contact = "pad" if on_deck else "ground"
        v_before = (b.v[0], b.v[1], b.v[2])
        yaw = quat_yaw(b.q)
        if on_deck:
            # stick to the deck where we touched (friction), feet on the deck plane
            d = np.array([b.p[0], b.p[1], surf]) - ts.pad_p_e_m
            rel = ts.R_e_m.T @ d
            self._contact_rel = (float(rel[0]), float(rel[1]), 0.0, yaw - ts.yaw_rad)
        else:
            self._contact_rel = (b.p[0], b.p[1], 0.0, yaw)
        if record:  # an airborne body meeting a surface (not a world that starts on one)
            v_surf = ts.pad_v_e_mps if on_deck else (0.0, 0.0, 0.0)
            # spread over _IMPACT_S in whole IMU periods: every IMU stream decimated to <= 50 Hz (what an
            # autopilot sends a companion) then integrates the same dv, not one spike times its own period
            n = self._n_imu * max(1, round(_IMPACT_S / (self._n_imu * self._h)))
            T = n * self._h
            self._impact_a_e = tuple((float(v_surf[i]) - v_before[i]) / T for i in range(3))  # type: ignore[assignment]
            self._impact_until_s = t + (n - 0.5) * self._h
        self._hold_on_surface(t, ts)

    def _hold_on_surface(self, t: float, ts: TargetState | None = None) -> None:
        """Put the vehicle on its contact surface: feet on it, moving with it, its attitude."""
        b = self.body
        gear = self.vehicle.gear_height_m
        rx, ry, _, ryaw = self._contact_rel
        if self.contact == "pad":
            ts = ts if ts is not None else self.target.state(t)
            R = ts.R_e_m
            foot = ts.pad_p_e_m + R @ np.array([rx, ry, 0.0])
            up = R[:, 2]
            p = foot + up * gear
            qm = ts.q_e_m_wxyz
            b.p[:] = p.tolist()
            b.v[:] = ts.pad_v_e_mps.tolist()
            b.q[:] = list(quat_mul((qm[0], qm[1], qm[2], qm[3]), (math.cos(0.5 * ryaw), 0.0, 0.0, math.sin(0.5 * ryaw))))
        else:
            b.p[:] = [rx, ry, gear]
            b.v[:] = [0.0, 0.0, 0.0]
            c, s = math.cos(0.5 * ryaw), math.sin(0.5 * ryaw)
            b.q[:] = [c, 0.0, 0.0, s]
        b.w[:] = [0.0, 0.0, 0.0]
        b.a[:] = [0.0, 0.0, 0.0]
        # at rest the accelerometer feels the normal force: +g along the surface normal, in body axes
        R_ = quat_to_matrix(b.q)
        g = self._g
        b.sf_q[:] = [g * R_[2][0], g * R_[2][1], g * R_[2][2]]
        if t < self._impact_until_s:
            self._add_impact_sf(R_)

    def _add_impact_sf(self, R_: Any) -> None:
        """The impact's deceleration into the specific force, in body axes (R^T a)."""
        sf, a = self.body.sf_q, self._impact_a_e
        for i in range(3):
            sf[i] += R_[0][i] * a[0] + R_[1][i] * a[1] + R_[2][i] * a[2]

    def _contact_update(self, t: float) -> None:
        b = self.body
        z_feet = b.p[2] - self.vehicle.gear_height_m
        if self.contact is None:
            if z_feet > self._deck_top_max:  # far above anything: the common case costs a comparison
                if z_feet > _AIRBORNE_CLEARANCE_M:
                    self._been_airborne = True
                return
            surf, on_deck, _ = self._surface(b.p[0], b.p[1], t)
            if z_feet <= surf:
                self._enter_contact(on_deck, t, surf, record=True)
            elif z_feet > surf + _AIRBORNE_CLEARANCE_M:
                self._been_airborne = True
            return
        # in contact: lift off if the body climbed clear of the surface, else stay on it
        # (the body was integrated from the surface's state, so compare accelerations)
        if self.contact == "pad":
            ts = self.target.state(t)
            a_surf = (ts.pad_v_e_mps[2] - self.target.state(t - self._h).pad_v_e_mps[2]) / self._h
        else:
            ts = None
            a_surf = 0.0
        if b.a[2] > a_surf + 1e-6:
            self.contact = None
            return
        self._hold_on_surface(t, ts)

    # ----------------------------------------------------------------- truth
    def _range_truth(self, t: float) -> float | None:
        """Distance from the CG along body -z to the first surface (deck square or ground)."""
        b = self.body
        R = quat_to_matrix(b.q)
        d = np.array([-R[0][2], -R[1][2], -R[2][2]])
        p = np.array(b.p)
        best: float | None = None
        if d[2] < -1e-6:
            best = float(p[2] / -d[2])
        ts = self.target.state(t)
        n = ts.R_e_m[:, 2]
        den = float(n @ d)
        if den < -1e-6:
            tt = float(n @ (ts.pad_p_e_m - p)) / den
            if tt > 0 and (best is None or tt < best):
                hit = p + tt * d - ts.pad_p_e_m
                hx, hy = float(ts.R_e_m[:, 0] @ hit), float(ts.R_e_m[:, 1] @ hit)
                x0, x1, y0, y1 = self._deck
                if x0 <= hx <= x1 and y0 <= hy <= y1:
                    best = tt
        return best

    def _store_history(self) -> None:
        b = self.body
        n = self._hist_len
        t = self.t_s
        if self._hist_n and self._hist[(self._hist_n - 1) % n][0] == t:
            i = (self._hist_n - 1) % n  # same instant (set_initial_state): replace, keep the grid uniform
        else:
            i = self._hist_n % n
            self._hist_n += 1
        q = b.q
        v = b.v
        self._hist[i] = (t, b.p[0], b.p[1], b.p[2], q[0], q[1], q[2], q[3], v[0], v[1], v[2])  # as in _substep

    def truth(self) -> TruthState:
        b = self.body
        t = self.t_s
        ts = self.target.state(t)
        if self.contact is not None:
            hs = 0.0
        else:
            z_feet = b.p[2] - self.vehicle.gear_height_m
            if z_feet > self._deck_top_max:
                hs = z_feet
            else:
                surf, _, _ = surface_below(b.p[0], b.p[1], ts, self._deck)
                hs = z_feet - surf
        return TruthState(
            t_s=t,
            p_e_m=np.array(b.p), v_e_mps=np.array(b.v), a_e_mps2=np.array(b.a),
            q_e_q_wxyz=np.array(b.q), omega_q_radps=np.array(b.w),
            wind_e_mps=np.array(self._wind_now),
            target_p_e_m=ts.p_ref_e_m, target_v_e_mps=ts.v_e_mps,
            q_e_m_wxyz=ts.q_e_m_wxyz, pad_p_e_m=ts.pad_p_e_m, pad_v_e_mps=ts.pad_v_e_mps,
            on_ground=self.contact is not None, contact=self.contact, armed=self.ctl.motors_on,
            rotor_thrust_n=np.array(b.f), height_above_surface_m=float(hs),
            biases={
                "gps_e_m": self.gps.bias_now, "target_gps_e_m": self.target_gps.bias_now,
                "baro_m": self.baro.bias_now, "mag_rad": self.mag.bias_now, "gyro_q_radps": self.imu.bias_now,
            },
        )

    def kinematics(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(p_e_m, v_e_mps, q_e_q_wxyz, pad_p_e_m, pad_v_e_mps)`` now: the same arrays as those
        :meth:`truth` fields, without building the rest of a TruthState (for a scorer that
        runs at the control rate and needs only the relative kinematics)."""
        b = self.body
        ts = self.target.state(self.t_s)
        return np.array(b.p), np.array(b.v), np.array(b.q), ts.pad_p_e_m, ts.pad_v_e_mps

    def _interp_row(self, t_s: float) -> tuple[tuple[float, ...], tuple[float, ...], float]:
        """(older row, newer row, weight of newer) bracketing a recent instant in the substep history.

        The rows are the history's tuples (t, p(3), q(4), v(3)); the same tuple twice when the
        instant falls on a stored step."""
        hist = self._hist
        n_buf = self._hist_len
        n = min(self._hist_n, n_buf)
        newest = (self._hist_n - 1) % n_buf
        t_new = hist[newest][0]
        t_old = hist[(self._hist_n - n) % n_buf][0]
        if t_s > t_new + 1e-9 or t_s < t_old - 1e-9:
            raise ValueError(
                f"pose requested at t={t_s:.4f} s but history covers [{t_old:.4f}, {t_new:.4f}] s "
                f"(last {HISTORY_S:g} s only; the future is not known)"
            )
        # history is uniform in time: index by arithmetic
        back = max((t_new - t_s) * self._rate, 0.0)
        j = int(math.floor(back))
        frac = back - j
        i1 = (newest - j) % n_buf
        if j >= n - 1 or frac < 1e-9:
            r = hist[i1]
            return r, r, 1.0
        i0 = (newest - j - 1) % n_buf
        return hist[i0], hist[i1], 1.0 - frac  # t = newer.t - frac * h

    # The interpolations below are written per component in floats where numpy would only apply
    # the same elementwise operation (identical IEEE results, no small-array overhead); the dot
    # products and the norm stay numpy's (``x.dot(x)`` is what np.linalg.norm computes).
    @staticmethod
    def _lerp3(a: tuple[float, ...], c: tuple[float, ...], i: int, u: float) -> np.ndarray:
        a0, a1, a2 = a[i], a[i + 1], a[i + 2]
        return np.array((a0 + (c[i] - a0) * u, a1 + (c[i + 1] - a1) * u, a2 + (c[i + 2] - a2) * u))

    def _quat_at(self, t_s: float, rows: tuple | None = None) -> np.ndarray:
        """Quaternion (w,x,y,z) at a recent instant: slerp of the substep history."""
        a, c, u = rows if rows is not None else self._interp_row(t_s)
        if a is c:
            return np.array(c[4:8])
        qa, qc = np.array(a[4:8]), np.array(c[4:8])
        dot = float(qa @ qc)
        if dot < 0:
            qc, dot = -qc, -dot
        if dot > 0.9995:
            q = qa + (qc - qa) * u
        else:
            th = math.acos(dot)
            q = (math.sin((1 - u) * th) * qa + math.sin(u * th) * qc) / math.sin(th)
        return q / math.sqrt(q.dot(q))

    def _pose_at(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Position and quaternion (w,x,y,z) at a recent instant: lerp + slerp of the substep history."""
        rows = self._interp_row(t_s)
        a, c, u = rows
        if a is c:
            return np.array(c[1:4]), np.array(c[4:8])
        return self._lerp3(a, c, 1, u), self._quat_at(t_s, rows)

    def _pos_vel_at(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Position and velocity at a recent instant (linear interpolation)."""
        a, c, u = self._interp_row(t_s)
        return self._lerp3(a, c, 1, u), self._lerp3(a, c, 8, u)

    def camera_pose(self, R_q_c: Rotation, p_q_c_m: np.ndarray, t_s: float | None = None) -> tuple[Rotation, np.ndarray]:
        """True camera pose (R_e_c, p_e_c_m) for extrinsic T_C^Q at ``t_s`` (default now), cf. (2.26).

        Raises ValueError for an instant outside the last ~2.5 s.
        """
        t = self.t_s if t_s is None else float(t_s)
        p, q = self._pose_at(t)
        x, y, z, w = R_q_c.as_quat().tolist()
        ql = q.tolist()  # the same numbers as floats: numpy-scalar arithmetic is several times slower
        q_ec = quat_mul(ql, (w, x, y, z))
        M = quat_to_matrix(ql)
        o = np.asarray(p_q_c_m, dtype=float)
        p_c = p + np.array(M) @ o
        return _rotation_from_q(q_ec), p_c

    def vehicle_pose(self, t_s: float | None = None) -> tuple[Rotation, np.ndarray]:
        """True (R_e_q, p_e_m) of the vehicle at a recent instant (as camera_pose with identity extrinsic)."""
        t = self.t_s if t_s is None else float(t_s)
        p, q = self._pose_at(t)
        return _rotation_from_q(q), p

    def vehicle_yaw(self, t_s: float | None = None) -> float:
        """True ENU yaw (Z-Y-X) of the vehicle at a recent instant: vehicle_pose's heading without a Rotation."""
        t = self.t_s if t_s is None else float(t_s)
        return quat_yaw(self._quat_at(t).tolist())

    def pad_pose(self, t_s: float | None = None) -> tuple[Rotation, np.ndarray]:
        """(R_e_m, p_e_m) of the pad centre at ``t_s`` (default now); exact at any t >= 0."""
        t = self.t_s if t_s is None else float(t_s)
        ts = self.target.state(t)
        return _rotation_from_q(ts.q_e_m_wxyz), ts.pad_p_e_m.copy()
