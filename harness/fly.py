"""The lockstep harness: one landing of a scenario, sitl World + Autopilot + the Lander, in simulated time.

A driver like the daemon, minus the sockets: it turns the simulated
autopilot's outputs into the measurement samples a MAVLink link would carry
(attitude 50 Hz, IMU 50 Hz (HIGHRES_IMU), local position 30 Hz, baro, rangefinder, the
target's GPS at its rate), feeds camera frames (rendered by sitl.camera and
processed by vision.PadTracker, or synthetic measurements from truth with the
thesis's noise model (2.27)) after a capture-to-delivery delay, and hands the
Lander's setpoints to the autopilot's offboard input (OFFBOARD for PX4,
GUIDED_NOGPS for ArduPilot) as the daemon would.  Deterministic for a seed.

Ground truth is read ONLY to render frames / make synthetic measurements
and to score the run (Table 4.2 layout, touchdown, velocity lag).

    res = fly("thesis", seed=1, control_hz=50, vision="synthetic")
    res.success, res.touchdown_error_m, res.rms["tracking_x_m"], res.to_dict()

``control_hz`` is a rate in Hz, or "thesis" for 10 Hz in the inertial stages
and 20 Hz in the relative stages (thesis 4.3.1).

``render_padless_frames`` (rendered vision only): by default a frame the
renderer's geometry proves shows no pad is not rendered nor searched; the
tracker gets the same miss a padless image gives (simulator shortcut,
see harness/camera.py).  True renders and searches every frame.
"""

from __future__ import annotations

import dataclasses
import heapq
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, Sequence

import numpy as np

from harness.camera import HarnessCamera, vision_available  # noqa: F401 - vision_available is public here
from harness.metrics import blind_stretch, contiguous_stretches, tilt_band_rms_deg
from estimation.measurements import (AttitudeSample, BaroSample, ImuSample, LandedStateSample, Phase,
                                     RangeSample, TargetGpsSample, VehicleNavSample)
from guidance.lander import Lander
from guidance.params import LanderConfig, load_lander_config
from sitl.autopilot import Autopilot, default_params
from sitl.scenario import Scenario, load_scenario
from sitl.vehicle import quat_yaw
from sitl.world import World


INERTIAL_PHASES = (Phase.RENDEZVOUS, Phase.ACQUISITION, Phase.ABORT)
RELATIVE_PHASES = (Phase.TRACKING, Phase.DESCENT, Phase.FINAL)

#: The thesis's Table 4.2 (RMS errors in simulation) for printing beside ours.
THESIS_TABLE_4_2 = {
    "rendezvous_along_track_mps": 1.1521,
    "rendezvous_cross_track_m": 1.1845,
    "acquisition_x_m": 1.1734,
    "acquisition_y_m": 2.9955,
    "tracking_x_m": 0.3382,
    "tracking_y_m": 0.7320,
    "gps_x_m": 2.4769,
    "gps_y_m": 2.0442,
    "mag_yaw_deg": 6.8675,
}


#: How long a landing is flown on after the first contact: the Lander declares LANDED only on contact
#: evidence (a stall of touchdown_stall_s 0.5 s at most, the autopilot's 1 s land detector), so the
#: record shows the landing end, and a lift-off after contact would show too.
POST_CONTACT_S = 1.5


@dataclass(frozen=True)
class LinkRates:
    """Rates of the streams a MAVLink link would give the companion (Hz)."""

    attitude_hz: float = 50.0
    imu_hz: float = 50.0
    nav_hz: float = 30.0
    baro_hz: float = 20.0
    range_hz: float = 20.0
    landed_state_hz: float = 5.0  # EXTENDED_SYS_STATE (the daemon asks for 5 Hz)


@dataclass(frozen=True)
class FlightResult:
    """The record of one lockstep landing (JSON-able via :meth:`to_dict`)."""

    scenario: str
    seed: int
    flavour: str
    control_hz: str
    vision: str
    success: bool
    outcome: str  # landed_on_pad | landed_off_pad | aborted | timeout
    reason: str
    phases: tuple[tuple[float, str, str, str], ...]
    phase_durations_s: dict[str, float]
    rms: dict[str, float]
    touchdown: dict[str, Any] | None
    touchdown_error_m: float
    touchdown_vh_rel_mps: float
    touchdown_vz_mps: float
    velocity_lag_s: float
    sim_time_s: float
    wall_time_s: float
    frames: int
    detections: int
    plot_path: str | None = None
    #: vision measurements the relative filter accepted / NIS-rejected this landing, and the longest
    #: stretch (s) between two accepted ones with rejections in between (issue 11: no lock-out)
    rel_accepted: int = 0
    rel_rejected: int = 0
    rel_longest_rejection_s: float = 0.0
    #: the camera time offset estimated at the end of the landing (t_capture = stamp + tau) and its
    #: std; nan when the filter does not estimate it
    time_offset_s: float = float("nan")
    time_offset_sigma_s: float = float("nan")
    #: RMS of the tilt command's 1-5 Hz band in DESCENT, deg (issue 12: chatter; harness/metrics.py)
    tilt_cmd_band_rms_deg: float = float("nan")
    #: time from the last pad fix to touchdown (s) and the relative estimate's horizontal error grown
    #: over it (m): the blind final's length and drift (nan without a touchdown)
    blind_time_s: float = float("nan")
    blind_drift_m: float = float("nan")
    #: time from the first contact to the Lander's LANDED (its contact evidence), s; nan when it did
    #: not declare LANDED within POST_CONTACT_S (it would keep pushing down, then re-acquire)
    landed_after_contact_s: float = float("nan")
    #: the feet's highest clearance above the surface under them in the POST_CONTACT_S after the first
    #: contact, m (truth): > a few cm = the vehicle lifted off the deck again (a hop, or flying on)
    lift_after_contact_m: float = float("nan")

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["phases"] = [list(p) for p in self.phases]
        return _jsonable(d)


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return None if not math.isfinite(float(x)) else float(x)
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def lander_config_for(scenario: Scenario, base: LanderConfig | None = None) -> LanderConfig:
    """The Lander's vehicle model from the scenario's vehicle *configuration* (mass, drag, thrust map).

    This is what a user writes in the companion's config for their airframe;
    it is not ground truth (the simulated vehicle also has disturbances,
    motor lag, wind the core does not know).
    """
    from sitl.vehicle import load_vehicle

    cfg = base or load_lander_config()
    veh = load_vehicle(scenario.vehicle)
    vm = dataclasses.replace(
        cfg.vehicle,
        mass_kg=float(veh.mass_kg),
        drag_coeff_q=tuple(float(c) for c in veh.drag_trans),
        thrust_map_a=float(veh.thrust_map_n[0]),
        thrust_map_b=float(veh.thrust_map_n[1]),
        thrust_map_c=float(veh.thrust_map_n[2]),
        thrust_map="quadratic",
    )
    return dataclasses.replace(cfg, vehicle=vm)


def fly(
    scenario: str | Path | Scenario,
    seed: int,
    *,
    control_hz: float | Literal["thesis"] = 50.0,
    vision: Literal["rendered", "synthetic", "auto"] = "synthetic",
    plot_dir: str | Path | None = None,
    flavour: Literal["px4", "ardupilot"] = "px4",
    lander_cfg: LanderConfig | None = None,
    ardupilot_thrust: Literal["thrust", "climb_rate"] = "thrust",
    max_sim_s: float | None = None,
    link: LinkRates = LinkRates(),
    pad: str | None = None,
    render_padless_frames: bool = False,
    mode: Literal["pilot", "px4_precland", "ardupilot_plnd"] = "pilot",
    vehicle_model: Literal["config", "exact"] = "config",
    _debug: dict | None = None,
    _part_cpu_s: dict[str, float] | None = None,
) -> FlightResult:
    """Fly one landing in lockstep and score it (see module docstring).

    ``_part_cpu_s`` (a dict, for scripts/bench_landing.py) turns on per-part CPU timers and
    receives the CPU seconds (process_time) spent in each part of the loop: see :class:`_PartClock`.
    Off (None) the loop runs untimed.

    ``mode``: ``pilot`` (the Lander flies, the default) or an autopilot-led landing,
    ``px4_precland`` / ``ardupilot_plnd`` (the Lander is only the sensor, its observations go to
    the simulated autopilot's own precision landing as LANDING_TARGET; the flavour follows the
    mode): see harness/autopilot_led.py.

    ``vehicle_model``: ``config`` (the default, issue 12) flies the Lander with the vehicle model of its
    own config, as a user writes it (``lander_cfg.vehicle``: mass, a drag figure, a thrust map), never
    the simulated airframe's parameters; ``exact`` hands it the simulated airframe's mass, drag and
    quadratic thrust map (:func:`lander_config_for`), for replicating the thesis.
    """
    wall0 = time.perf_counter()
    if vehicle_model not in ("config", "exact"):
        raise ValueError(f"vehicle_model must be 'config' or 'exact', got {vehicle_model!r}")
    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    if pad is not None:
        sc = sc.with_overrides(pad=pad)
    if vision == "auto":
        vision = "rendered" if vision_available() else "synthetic"
    if vision not in ("rendered", "synthetic"):
        raise ValueError(f"vision must be 'rendered' or 'synthetic', got {vision!r}")
    if control_hz != "thesis" and not (isinstance(control_hz, (int, float)) and 2.0 <= float(control_hz) <= 200.0):
        raise ValueError(f"control_hz must be in [2, 200] Hz or 'thesis', got {control_hz!r}")
    led = None
    if mode != "pilot":
        from harness.autopilot_led import FLAVOUR_OF_MODE

        if mode not in FLAVOUR_OF_MODE:
            raise ValueError(f"mode must be 'pilot', 'px4_precland' or 'ardupilot_plnd', got {mode!r}")
        flavour = FLAVOUR_OF_MODE[mode]  # type: ignore[assignment]
    world = World(sc, seed)
    ap_params = default_params(flavour)
    if mode == "ardupilot_plnd":
        # what a user landing on a moving pad sets: PLND_ENABLED = 1, PLND_TYPE = 1 (companion) and
        # PLND_OPTIONS bit 0 (moving target: the KF's target velocity feeds the position controller);
        # every other PLND_* stays stock (harness/autopilot_led.py)
        ap_params = dataclasses.replace(ap_params, plnd=dataclasses.replace(ap_params.plnd, plnd_enabled=1, plnd_type=1,
                                                                            plnd_options=ap_params.plnd.plnd_options | 1))
    if flavour == "ardupilot" and ardupilot_thrust == "thrust":
        ap_params = dataclasses.replace(ap_params, guided=dataclasses.replace(ap_params.guided, options=ap_params.guided.options | 8))
    ap = Autopilot(world, flavour, ap_params)
    cfg = lander_config_for(sc, lander_cfg) if vehicle_model == "exact" else (lander_cfg or load_lander_config())
    if flavour == "ardupilot":
        g = ap_params.guided  # the climb-rate scale the autopilot applies (WPNAV_SPEED_UP / _DN)
        cfg = dataclasses.replace(cfg, height=dataclasses.replace(cfg.height, max_climb_rate_mps=g.speed_up_mps,
                                                                    max_descent_rate_mps=g.speed_down_mps))
    lander = Lander(cfg, flavour)
    lander.set_thrust_flown(not (flavour == "ardupilot" and ardupilot_thrust == "climb_rate"))
    cam = HarnessCamera(vision, sc, world, world.rng("harness_camera"), render_padless_frames=render_padless_frames)
    rec = _Recorder(world, lander)
    if mode != "pilot":
        from harness.autopilot_led import AutopilotLedLanding

        led = AutopilotLedLanding(mode, ap, lander, sc.camera_rate_hz)
    if _part_cpu_s is not None:  # the loop below then calls timing proxies instead of the objects themselves
        clock = _PartClock()
        ap, lander, cam, rec = (clock.wrap(ap, "world+autopilot"), clock.wrap(lander, "lander"),
                                clock.wrap(cam, "camera", {"capture": "camera capture", "process": "camera process"}),
                                clock.wrap(rec, "recorder"))

    base_dt = 0.01
    t_end = min(sc.duration_s, max_sim_s) if max_sim_s else sc.duration_s
    next_t = {"att": 0.0, "imu": 0.0, "nav": 0.0, "baro": 0.0, "range": 0.0, "cam": 0.5, "ctl": 0.0, "landed": 0.0}
    pending: list[tuple[float, int, Any]] = []  # (deliver_at, seq, item)
    seq = 0
    started = False
    start_tries_after = 1.0
    commanding = False
    offboard_mode = "OFFBOARD" if flavour == "px4" else "GUIDED_NOGPS"
    hold_mode = "hold"
    end_reason = ""
    t_touch: float | None = None
    lift_m = float("nan")  # lift_after_contact_m
    cam_period = 1.0 / sc.camera_rate_hz
    ctl_rate = lambda ph: (20.0 if ph in RELATIVE_PHASES else 10.0) if control_hz == "thesis" else float(control_hz)  # noqa: E731

    while world.t_s < t_end:
        readings = ap.step(base_dt)
        t = world.t_s
        for r in readings:
            k = type(r).__name__
            if k == "ImuReading" and r.t_s >= next_t["imu"] - 1e-9:
                next_t["imu"] = r.t_s + 1.0 / link.imu_hz
                lander.on_imu(ImuSample(r.t_s, np.asarray(r.accel_q_mps2), np.asarray(r.gyro_q_radps)))
            elif k == "TargetGpsReading":
                lander.on_target_gps(TargetGpsSample(r.t_s, np.asarray(r.p_e_m), np.asarray(r.v_e_mps)))
                if led is not None:
                    led.on_target_gps(r.p_e_m)
            elif k == "BaroReading" and r.t_s >= next_t["baro"] - 1e-9:
                next_t["baro"] = r.t_s + 1.0 / link.baro_hz
                lander.on_baro(BaroSample(r.t_s, float(r.alt_m)))
            elif k == "RangeReading" and r.t_s >= next_t["range"] - 1e-9:
                next_t["range"] = r.t_s + 1.0 / link.range_hz
                rc = sc.sensors.range
                lander.on_range(RangeSample(r.t_s, r.distance_m, getattr(rc, "min_m", 0.2), getattr(rc, "max_m", 7.0)))
            if k in _Recorder.READINGS:  # the recorder scores only these (skips ~17k IMU / baro calls a landing)
                rec.on_reading(r)
        att_due, nav_due = t >= next_t["att"] - 1e-9, t >= next_t["nav"] - 1e-9
        if att_due or nav_due:
            nav = ap.nav  # only when a stream is due: each new NavState builds a scipy Rotation
        if att_due:
            next_t["att"] = t + 1.0 / link.attitude_hz
            if nav.attitude_valid:
                lander.on_attitude(AttitudeSample(t, nav.R_e_q, np.asarray(nav.rates_q_radps)))
                if led is not None:
                    led.on_attitude(nav.R_e_q)
        if nav_due:
            next_t["nav"] = t + 1.0 / link.nav_hz
            if nav.position_valid:
                lander.on_nav(VehicleNavSample(t, np.asarray(nav.p_e_m), np.asarray(nav.v_e_mps)))
                if led is not None:
                    led.on_nav(t, nav.p_e_m)
        if t >= next_t["landed"] - 1e-9:
            next_t["landed"] = t + 1.0 / link.landed_state_hz
            lander.on_landed_state(LandedStateSample(t, int(ap.landed_state)))  # the autopilot's land detector
        if t >= next_t["cam"] - 1e-9:
            next_t["cam"] += cam_period
            item = cam.capture(t)
            delay = max(0.0, sc.camera_delay_s + cam.rng.normal(0.0, sc.camera_delay_jitter_s))
            seq += 1
            heapq.heappush(pending, (t + delay, seq, item))
        while pending and pending[0][0] <= t + 1e-9:
            _, _, item = heapq.heappop(pending)
            obs = cam.process(item, lander)
            lander.on_frame_detections(obs)
            if led is not None:
                led.on_frame(t, obs)
        if led is not None:
            led.tick(t)  # autopilot-led: the GCS side; no Lander setpoints
        elif t >= next_t["ctl"] - 1e-9:
            next_t["ctl"] = t + 1.0 / ctl_rate(lander.phase)
            if not started and t >= start_tries_after:
                ok, why = lander.start(t)
                started = ok
                if not ok:
                    start_tries_after = t + 0.5
                    if t > 15.0:
                        end_reason = f"could not start: {why}"
                        break
            sp = lander.step(t)
            if sp.active:
                thrust = sp.thrust_norm
                if flavour == "ardupilot" and ardupilot_thrust == "climb_rate":
                    thrust = lander._hctl.climb_rate_to_thrust(sp.climb_rate_mps) if sp.phase != Phase.LANDED else 0.0
                ap.on_attitude_target(sp.R_e_q_target, float(thrust))
                if ap.mode.name != offboard_mode and ap.setpoint_stream_ok() and not commanding:
                    if ap.request_mode(offboard_mode).result.name == "ACCEPTED":
                        commanding = True
                elif commanding and ap.mode.name != offboard_mode:
                    lander.abort(t, f"autopilot left {offboard_mode} ({ap.mode.name})")
            elif commanding:
                ap.request_mode(hold_mode)  # hand back: the autopilot holds on its own
                commanding = False
            rec.on_control(t, sp)
            if started and lander.phase == Phase.IDLE:
                end_reason = end_reason or f"handed back: {lander.transitions[-1][3]}"
                break
        if world.touchdown is not None and t_touch is None:
            t_touch = t
            lift_m = 0.0
        if t_touch is not None:
            lift_m = max(lift_m, world.feet_clearance_m())
            if t - t_touch > POST_CONTACT_S:
                break

    wall = time.perf_counter() - wall0
    if _part_cpu_s is not None:
        ap, lander, cam, rec = (o._obj for o in (ap, lander, cam, rec))  # type: ignore[attr-defined]
        _part_cpu_s.update(clock.exclusive_s)
        _part_cpu_s["harness loop"] = time.process_time() - clock.t0 - sum(clock.exclusive_s.values())
    if _debug is not None:
        _debug.update(recorder=rec, lander=lander, world=world, autopilot=ap)
    res = rec.result(sc, seed, flavour, control_hz, vision, end_reason, wall)
    res = dataclasses.replace(res, lift_after_contact_m=float(lift_m))
    if led is not None:
        res = dataclasses.replace(res, reason=f"{res.reason} [{led.summary()}]")
    if plot_dir is not None:
        path = Path(plot_dir) / f"{sc.name}_seed{seed}_{flavour}_{control_hz}.png"
        rec.plot(path, res)
        res = dataclasses.replace(res, plot_path=str(path))
    return res


def _rot_z_inv(yaw: float, v: np.ndarray) -> np.ndarray:
    """R_z(-yaw) v: an E vector in the frame E rotated by ``yaw`` about z (Q0 for the vehicle's yaw)."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([c * v[0] + s * v[1], -s * v[0] + c * v[1], v[2]])


class _PartClock:
    """Exclusive CPU time (process_time) per part of the lockstep loop, for benchmarking only.

    ``wrap(obj, part)`` returns a proxy whose method calls are timed and charged to ``part``;
    a timed call made inside another (the camera asking the Lander for the attitude at the
    capture time) is charged to the inner part only, so the parts add up to the total.
    Attribute reads (``ap.nav``, ``lander.phase``) pass through untimed.
    """

    def __init__(self) -> None:
        self.exclusive_s: dict[str, float] = {}
        self._stack: list[list[float]] = []
        self.t0 = time.process_time()

    def wrap(self, obj: Any, part: str, per_method: dict[str, str] | None = None) -> Any:
        return _TimedProxy(obj, self, part, per_method or {})

    def call(self, part: str, fn: Any, *args: Any, **kwargs: Any) -> Any:
        stack = self._stack
        frame = [time.process_time(), 0.0]  # start, time charged to nested timed calls
        stack.append(frame)
        try:
            return fn(*args, **kwargs)
        finally:
            stack.pop()
            total = time.process_time() - frame[0]
            self.exclusive_s[part] = self.exclusive_s.get(part, 0.0) + total - frame[1]
            if stack:
                stack[-1][1] += total


class _TimedProxy:
    """Forwards to ``_obj``; bound methods come back wrapped in the clock (see _PartClock)."""

    def __init__(self, obj: Any, clock: _PartClock, part: str, per_method: dict[str, str]) -> None:
        self._obj, self._clock, self._part, self._per_method = obj, clock, part, per_method

    def __getattr__(self, name: str) -> Any:
        attr = getattr(self._obj, name)
        if not callable(attr) or name.startswith("__"):
            return attr
        part, clock = self._per_method.get(name, self._part), self._clock
        w = lambda *a, **k: clock.call(part, attr, *a, **k)  # noqa: E731
        self.__dict__[name] = w  # found directly from now on (__getattr__ only runs on a miss)
        return w


def along_track_error_mps(v_e_mps: np.ndarray, heading_rad: np.ndarray, v_m_flown_mps: np.ndarray,
                          v_m_configured_mps: float) -> np.ndarray:
    """Table 4.2's rendezvous along-track error per step: the speed commanded along the intercept
    heading (3.4) minus the ground velocity's component along it.  Scored against the v_m flown at
    each step, because the approach speed adapts to a fast target (guidance.lander._approach_speed)
    and the configured v_m is only its floor; a step that reported none falls back to the configured."""
    v_m = np.where(np.isfinite(v_m_flown_mps), v_m_flown_mps, v_m_configured_mps)
    h = np.stack([np.cos(heading_rad), np.sin(heading_rad)], axis=-1)
    return v_m - np.sum(np.asarray(v_e_mps, dtype=float) * h, axis=-1)


CHAR_WIDTH_FRAC = 0.013  # one 7-pt character of a phase name, as a fraction of the time panel's width


def phase_label_levels(times_s: Sequence[float], names: Sequence[str], span_s: float, n_levels: int = 3) -> list[int]:
    """Stacking level of each phase name above the plot, so that names of phases entered close
    together (ACQUISITION then TRACKING 0.4 s later) do not print over each other: a name goes
    on the lowest level where the previous name (its estimated width) has ended, cycling when
    all levels are taken."""
    ends: list[float] = [-math.inf] * n_levels
    out: list[int] = []
    for k, (t, name) in enumerate(zip(times_s, names)):
        width = (len(name) + 1) * CHAR_WIDTH_FRAC * max(span_s, 1e-9)
        lev = next((i for i in range(n_levels) if t >= ends[i]), k % n_levels)
        ends[lev] = t + width
        out.append(lev)
    return out


class _Recorder:
    """Truth + estimates per control step, for scoring only."""

    READINGS = frozenset({"GpsReading", "MagReading"})  # the sensor readings on_reading scores

    def __init__(self, world: World, lander: Lander) -> None:
        self.world = world
        self.lander = lander
        self.rows: list[tuple] = []
        self.gps_err: list[np.ndarray] = []
        self.mag_err: list[float] = []

    def on_reading(self, r: Any) -> None:
        k = type(r).__name__
        try:
            if k == "GpsReading":
                _, p = self.world.vehicle_pose(r.t_s)
                self.gps_err.append(np.asarray(r.p_e_m)[:2] - p[:2])
            elif k == "MagReading":
                yaw = self.world.vehicle_yaw(r.t_s)
                self.mag_err.append(math.remainder(float(r.yaw_enu_rad) - yaw, 2 * math.pi))
        except ValueError:
            pass

    def on_control(self, t: float, sp) -> None:
        tr = self.world.truth()
        # True Q0 = E rotated by the true yaw, straight from the quaternion (no scipy Rotation: this
        # runs at the control rate and the Rotation round trip cost more than the rest of the row).
        yaw = quat_yaw(tr.q_e_q_wxyz)
        rel_e = tr.pad_p_e_m - tr.p_e_m
        rel_q0 = _rot_z_inv(yaw, rel_e)
        vrel_q0 = _rot_z_inv(yaw, tr.pad_v_e_mps - tr.v_e_mps)
        st = self.lander.status()
        # The relative estimate the step at t flew on (predicted to t), else predicted here: the same numbers.
        est = self.lander.step_relative
        if est is None or est.t_s != t:
            est = self.lander.rel.predict(t) if self.lander.rel.initialised else None
        est_p = est.p_rel_q0_m if est is not None else np.full(3, np.nan)
        est_v = est.v_rel_q0_mps if est is not None else np.full(3, np.nan)
        # Relative position from the two GPS estimates (what the inertial stages fly on): the ones the
        # step at t just used when it got that far, else asked for (the same numbers, a CV prediction less).
        si = self.lander.step_inertial
        if si is not None and si[0] == t:
            _, p_q, p_s = si
        else:
            p_q, _ = self.lander._veh.at(t)
            p_s, _ = self.lander._target_at(t)
        # Before the first vehicle / target GPS fix the core's positions are placeholders (zeros):
        # no GPS-relative figure exists yet (plotting them drew a spike from 0).
        known = self.lander._veh.t_s is not None and self.lander._tgt.t_s is not None
        gps_rel = (p_s - p_q)[:2] if known else np.full(2, np.nan)
        heading = math.radians(st.get("heading_deg", float("nan")))
        self.rows.append((t, sp.phase, tr.p_e_m.copy(), tr.v_e_mps.copy(), tr.pad_p_e_m.copy(), rel_e, rel_q0, vrel_q0,
                          est_p, est_v, gps_rel, heading, st.get("e_cross_track_m", float("nan")),
                          st.get("v_m_mps", float("nan")), float(sp.roll_rad), float(sp.pitch_rad),
                          self.lander._last_seen_s))

    def result(self, sc: Scenario, seed: int, flavour: str, control_hz, vision: str, end_reason: str, wall: float) -> FlightResult:
        L = self.lander
        rows = self.rows
        t = np.array([r[0] for r in rows]) if rows else np.zeros(0)
        ph = [r[1] for r in rows]
        def sel(phases):
            return np.array([p in phases for p in ph], dtype=bool) if rows else np.zeros(0, bool)
        def rms(x):
            x = np.asarray(x, dtype=float)
            x = x[np.isfinite(x)]
            return float(np.sqrt(np.mean(x * x))) if x.size else float("nan")
        rms_d: dict[str, float] = {}
        m = sel((Phase.RENDEZVOUS,))
        if m.any():
            rms_d["rendezvous_along_track_mps"] = rms(along_track_error_mps(
                np.array([r[3][:2] for r in rows])[m], np.array([r[11] for r in rows])[m],
                np.array([r[13] for r in rows])[m], L.cfg.rendezvous.v_m_mps))
            rms_d["rendezvous_cross_track_m"] = rms(np.array([r[12] for r in rows])[m])
        else:
            rms_d["rendezvous_along_track_mps"] = rms_d["rendezvous_cross_track_m"] = float("nan")
        m = sel((Phase.ACQUISITION,))
        rel_e = np.array([r[5][:2] for r in rows]) if rows else np.zeros((0, 2))
        rms_d["acquisition_x_m"] = rms(rel_e[m, 0]) if m.any() else float("nan")
        rms_d["acquisition_y_m"] = rms(rel_e[m, 1]) if m.any() else float("nan")
        m = sel(RELATIVE_PHASES)
        rel_q0 = np.array([r[6] for r in rows]) if rows else np.zeros((0, 3))
        est_p = np.array([r[8] for r in rows]) if rows else np.zeros((0, 3))
        rms_d["tracking_x_m"] = rms(rel_q0[m, 0]) if m.any() else float("nan")
        rms_d["tracking_y_m"] = rms(rel_q0[m, 1]) if m.any() else float("nan")
        m2 = sel((Phase.DESCENT, Phase.FINAL))  # after the first alignment: the steady tracking of the descent
        rms_d["tracking_aligned_x_m"] = rms(rel_q0[m2, 0]) if m2.any() else float("nan")
        rms_d["tracking_aligned_y_m"] = rms(rel_q0[m2, 1]) if m2.any() else float("nan")
        rms_d["tracking_est_err_x_m"] = rms(est_p[m, 0] - rel_q0[m, 0]) if m.any() else float("nan")
        rms_d["tracking_est_err_y_m"] = rms(est_p[m, 1] - rel_q0[m, 1]) if m.any() else float("nan")
        ge = np.array(self.gps_err) if self.gps_err else np.zeros((0, 2))
        rms_d["gps_x_m"] = rms(ge[:, 0]) if len(ge) else float("nan")
        rms_d["gps_y_m"] = rms(ge[:, 1]) if len(ge) else float("nan")
        rms_d["mag_yaw_deg"] = math.degrees(rms(self.mag_err)) if self.mag_err else float("nan")

        lag = self._velocity_lag(t, ph, rows)
        tilt_band = tilt_band_rms_deg(t, [r[14] for r in rows], [r[15] for r in rows], sel((Phase.DESCENT,)))
        blind_s, blind_m = self._blind(t, rows, self.world.touchdown)
        trs = tuple((float(a), b.value, c.value, d) for a, b, c, d in L.transitions)
        durations: dict[str, float] = {}
        t_last = float(t[-1]) if len(t) else 0.0
        for i, tr in enumerate(trs):
            t1 = trs[i + 1][0] if i + 1 < len(trs) else t_last
            durations[tr[2]] = durations.get(tr[2], 0.0) + (t1 - tr[0])
        td = self.world.touchdown
        aborted = any(tr[2] == Phase.ABORT.value for tr in trs)
        if td is not None:
            outcome = "landed_on_pad" if td.on_pad else "landed_off_pad"
            reason = f"touchdown on the {td.surface}, {td.error_m:.3f} m from the pad centre"
            if aborted:
                reason += " (after an abort)"
        elif aborted:
            outcome = "aborted"
            reason = next(tr[3] for tr in trs if tr[2] == Phase.ABORT.value)
        else:
            outcome = "timeout"
            reason = end_reason or f"no touchdown within {t_last:.0f} s (phase {L.phase.value})"
        t_landed = next((tr[0] for tr in trs if tr[2] == Phase.LANDED.value), None)
        landed_after = (t_landed - td.t_s) if (td is not None and t_landed is not None) else float("nan")
        if td is not None and t_landed is None and not aborted:
            reason += f" (no LANDED within {POST_CONTACT_S:.1f} s of contact)"
        success = td is not None and td.on_pad and not aborted
        tdd = dataclasses.asdict(td) if td is not None else None
        return FlightResult(
            scenario=sc.name, seed=int(seed), flavour=flavour, control_hz=str(control_hz), vision=vision,
            success=bool(success), outcome=outcome, reason=reason, phases=trs, phase_durations_s=durations,
            rms=rms_d, touchdown=tdd,
            touchdown_error_m=float(td.error_m) if td else float("nan"),
            touchdown_vh_rel_mps=float(td.vh_rel_mps) if td else float("nan"),
            touchdown_vz_mps=float(td.vz_mps) if td else float("nan"),
            velocity_lag_s=lag, sim_time_s=float(self.world.t_s), wall_time_s=float(wall),
            frames=int(L._frames), detections=int(L._detections),
            rel_accepted=int(L.rel.n_accepted), rel_rejected=int(L.rel.n_rejected),
            rel_longest_rejection_s=float(L.rel.longest_rejection_s),
            time_offset_s=float(L.rel.time_offset_s) if L.cfg.relative.estimate_time_offset else float("nan"),
            time_offset_sigma_s=float(L.rel.time_offset_sigma_s),
            tilt_cmd_band_rms_deg=tilt_band, blind_time_s=blind_s, blind_drift_m=blind_m,
            landed_after_contact_s=float(landed_after),
        )

    @staticmethod
    def _blind(t: np.ndarray, rows: list, td: Any) -> tuple[float, float]:
        """(blind time, drift) of the last stretch before touchdown (harness/metrics.blind_stretch)."""
        if td is None or not len(t):
            return float("nan"), float("nan")
        k = int(np.searchsorted(t, float(td.t_s), side="right")) - 1
        if k < 0:
            return float("nan"), float("nan")
        t_fix = rows[k][16]
        if t_fix is None:
            return float("nan"), float("nan")

        def est_err(i: int) -> np.ndarray:
            return np.asarray(rows[i][8][:2], dtype=float) - np.asarray(rows[i][6][:2], dtype=float)

        # the first control step that had fused that last fix (its capture time is earlier than its fusion)
        j = next((i for i in range(k + 1) if rows[i][16] is not None and rows[i][16] >= t_fix), k)
        return blind_stretch(float(td.t_s), float(t_fix), est_err(j), est_err(k))

    @staticmethod
    def _velocity_lag(t: np.ndarray, ph: list, rows: list) -> float:
        """Lag of the estimated relative velocity behind the truth (cross-correlation peak), s."""
        if len(t) < 20:
            return float("nan")
        m = np.array([p in (Phase.TRACKING, Phase.DESCENT) for p in ph])
        est_v = np.array([r[9][:2] for r in rows])
        true_v = np.array([r[7][:2] for r in rows])
        ok = m & np.all(np.isfinite(est_v), axis=1)
        if ok.sum() < 20:
            return float("nan")
        # Only contiguous tracking: use the longest run of consecutive samples (the first of equals).
        sl = max(contiguous_stretches(ok), key=lambda x: x.stop - x.start)
        ts, ev = t[sl], est_v[sl]
        if len(ts) < 20:
            return float("nan")
        lags = np.arange(-0.3, 1.0 + 1e-9, 0.005)
        best, best_c = float("nan"), -np.inf
        ev0 = ev - ev.mean(axis=0)
        for lag in lags:
            tv = np.stack([np.interp(ts - lag, t, true_v[:, i]) for i in range(2)], axis=1)
            tv0 = tv - tv.mean(axis=0)
            den = math.sqrt(float(np.sum(ev0 * ev0)) * float(np.sum(tv0 * tv0)))
            if den <= 0:
                continue
            c = float(np.sum(ev0 * tv0)) / den
            if c > best_c:
                best, best_c = float(lag), c
        return best

    def plot(self, path: Path, res: FlightResult) -> None:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        path.parent.mkdir(parents=True, exist_ok=True)
        rows = self.rows
        if not rows:
            return
        t = np.array([r[0] for r in rows])
        pq = np.array([r[2] for r in rows])
        pp = np.array([r[4] for r in rows])
        rel_e = np.array([r[5] for r in rows])
        gps_rel = np.array([r[10] for r in rows])
        fig = plt.figure(figsize=(14, 8))
        # tight_layout ignores a 3-D axes' z label: leave it its own gap before the time panels
        gs = fig.add_gridspec(2, 2, width_ratios=(1.0, 1.1), left=0.02, right=0.97, bottom=0.08, top=0.9,
                              wspace=0.28, hspace=0.12)
        ax = fig.add_subplot(gs[:, 0], projection="3d")
        ax.plot(pq[:, 0], pq[:, 1], pq[:, 2], label="quadrotor")
        ax.plot(pp[:, 0], pp[:, 1], pp[:, 2], label="pad")
        ax.set_xlabel("East [m]"); ax.set_ylabel("North [m]"); ax.set_zlabel("Up [m]", labelpad=6)
        ax.set_title(f"{res.scenario} seed {res.seed}: {res.outcome} ({res.touchdown_error_m:.3f} m)")
        ax.legend()
        span = float(t[-1] - t[0]) if len(t) > 1 else 1.0
        levels = phase_label_levels([tr[0] for tr in res.phases], [tr[2] for tr in res.phases], span)
        for i, name in enumerate(("x (East)", "y (North)")):
            a = fig.add_subplot(gs[i, 1])
            a.plot(t, rel_e[:, i], label="actual relative error")
            a.plot(t, gps_rel[:, i], label="relative error from GPS", alpha=0.7)
            for tr, lev in zip(res.phases, levels):
                a.axvline(tr[0], color="k", lw=0.6, ls="--")
                if i == 0:  # names once, above the top panel, stacked where phases follow closely
                    near_end = tr[0] > t[0] + span * (1.0 - CHAR_WIDTH_FRAC * (len(tr[2]) + 1))
                    a.text(tr[0], 1.02 + 0.07 * lev, tr[2], fontsize=7, ha="right" if near_end else "left",
                           va="bottom", transform=a.get_xaxis_transform(), clip_on=False)
            a.set_ylabel(f"{name} [m]")
            a.grid(True, alpha=0.3)
            if i == 0:
                a.legend(fontsize=8)
                a.tick_params(labelbottom=False)
        fig.axes[-1].set_xlabel("time [s]")
        fig.savefig(path, dpi=90)
        plt.close(fig)
