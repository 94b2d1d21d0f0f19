"""The sans-IO landing core: measurements in (each with its own timestamp), setpoints out.

Both drivers call exactly this object: the asyncio daemon (real time, MAVLink)
and the lockstep harness (simulated time).  It never sees ground truth and
never reads a clock: every call is handed its time.

    lander = Lander(cfg, autopilot="px4")
    lander.on_attitude(s); lander.on_imu(s); lander.on_nav(s); lander.on_target_gps(s)
    lander.on_baro(s); lander.on_range(s); lander.on_frame_detections(obs_or_miss)
    ok, why = lander.start(t)
    sp = lander.step(t)            # estimation/measurements.Setpoint

Stages (thesis ch. 3): RENDEZVOUS (3.4)-(3.10) on the inertial estimates ->
ACQUISITION (3.11)-(3.14) with a search pattern -> TRACKING (3.16)-(3.18) on
the relative estimate (3.15) -> DESCENT (ramp, frozen while the error is
large) -> FINAL (blind, on prediction) -> LANDED.  Integrators are seeded
across the inertial/relative switch (3.19).  Height: (3.26) with the thrust
map (4.1) and an online hover-thrust estimate.  ABORT climbs to a safe height,
holds, then hands back (``Setpoint.active`` False).
"""

from __future__ import annotations

import bisect
import math
from collections import deque
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from scipy.spatial.transform import Rotation

from estimation.attitude_history import AttitudeHistory

from estimation.measurements import (
    AttitudeSample,
    BaroSample,
    FrameMiss,
    ImuSample,
    LANDED_ON_GROUND,
    LandedStateSample,
    PadObservation,
    Phase,
    RangeSample,
    Setpoint,
    TargetGpsSample,
    VehicleNavSample,
)
from estimation.height import HeightEstimator
from estimation.inertial import TargetCvFilter
from estimation.rotations import rotation_from_euler_zyx
from estimation.relative import (
    RelativeEstimator,
    RelativeState,
    relative_velocity_init_q0,
    vehicle_accel_q0_from_imu,
    yaw_of,
    yaw_rate_from_body_rates,
)
from guidance.acquisition import AcquisitionController
from guidance.descent_profile import DescentProfile
from guidance.envelope import adapted_v_m, approach_cap_mps, envelope_of
from guidance.feasibility import FeasibilityMonitor
from guidance.height import HeightController, HoverThrustEstimator, ThrustMap
from guidance.impact import ImpactDetector, thrust_specific_force_mps2
from guidance.inversion import G_MPS2, invert, rot2, rot2_apply, tilted_drag_feedforward
from guidance.params import LanderConfig
from guidance.rendezvous import RendezvousController
from guidance.state_machine import ACTIVE, StateMachine
from guidance.switching import rotate_integrator
from guidance.tracking import DescentRamp, TrackingController, predicted_contact_error_m
from guidance.view import view_offset_q0
from guidance.wind import WindEstimator

P = Phase

#: 'contact' touchdown: how long a vehicle must have stopped descending with the rangefinder at its
#: minimum (close to a surface) to count as on it; without the rangefinder, touchdown_stall_s.
# the rangefinder at its minimum this long in DESCENT: on the surface (or right over it), go FINAL
_ON_SURFACE_S = 0.3
_RANGE_STALL_S = 0.1
#: the rangefinder this far above its minimum, on every reading for _OFF_SURFACE_S: the vehicle is off
#: the surface it had under its feet (clears FINAL's "surface under the feet" latch; a dropped ping or
#: a bounce of a few centimetres does not)
_OFF_SURFACE_M = 0.15
_OFF_SURFACE_S = 0.5
#: tracking.deck_edge_m: the surface under the vehicle below the pad on every reading this long (3-4
#: sonar readings at 20-25 Hz: one false long echo is not an edge)
_DECK_EDGE_S = 0.15


@dataclass
class _Streak:
    """Consecutive *valid* rangefinder readings meeting a condition: when the streak began, its last
    reading, how many.  A dropped ping (no echo: a real sonar on the deck reads None below its
    minimum) neither extends nor ends it -- one long echo followed by silence is not a streak."""

    since_s: float | None = None
    last_s: float = -math.inf
    n: int = 0

    def hit(self, t_s: float) -> None:
        if self.since_s is None:
            self.since_s, self.n = t_s, 0
        self.last_s, self.n = t_s, self.n + 1

    def reset(self) -> None:
        self.since_s, self.n = None, 0

    def held(self, t_s: float, min_s: float, min_n: int) -> bool:
        """At least ``min_n`` readings spanning ``min_s``, the last one fresh (< 0.3 s old)."""
        return (self.since_s is not None and self.n >= min_n and self.last_s - self.since_s >= min_s
                and t_s - self.last_s < 0.3)


@dataclass
class _Inertial:
    """Latest vehicle / target inertial estimates, extrapolated at constant velocity to the query time."""

    t_s: float | None = None
    p_e: np.ndarray = field(default_factory=lambda: np.zeros(3))
    v_e: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def at(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        if self.t_s is None:
            return self.p_e.copy(), self.v_e.copy()
        dt = min(max(t_s - self.t_s, 0.0), 1.0)  # never extrapolate a stale estimate far
        return self.p_e + self.v_e * dt, self.v_e.copy()


class Lander:
    """The landing core (see module docstring). Not thread-safe: one driver calls it."""

    def __init__(self, cfg: LanderConfig | None = None, autopilot: Literal["px4", "ardupilot"] = "px4") -> None:
        if autopilot not in ("px4", "ardupilot"):
            raise ValueError(f"Lander: autopilot must be 'px4' or 'ardupilot', got {autopilot!r}")
        self.cfg = cfg or LanderConfig()
        self.autopilot = autopilot
        v = self.cfg.vehicle
        self._drag = np.asarray(v.drag_coeff_q, dtype=float)
        self._att = AttitudeHistory(capacity=512, max_hold_s=0.1)
        self._last_att: AttitudeSample | None = None
        self._veh = _Inertial()
        self._tgt = _Inertial()
        self._baro: BaroSample | None = None
        self._range: RangeSample | None = None
        self._range_low_n = 0  # consecutive rangefinder readings at the sensor's minimum
        self._range_low_since_s: float | None = None  # when that streak began
        self._range_high = _Streak()  # valid readings clearly above it (off the surface)
        #: tracking.deck_edge_m: valid readings putting the surface below the pad, the last such depth (m),
        #: and the sonar offset b_sonar at this FINAL's start (what "at the pad's level" reads as)
        self._below_pad = _Streak()
        self._below_pad_m = 0.0
        self._b_sonar_ref_m = 0.0
        #: the autopilot's land detector (EXTENDED_SYS_STATE): its last state, and when it last
        #: changed to ON_GROUND (None = not on the ground since the last other state)
        self._ap_landed_state: LandedStateSample | None = None
        self._ap_on_ground_since: float | None = None
        self._final_range_min = False  # the rangefinder read its minimum in this FINAL (no go-around after)
        self._last_imu: ImuSample | None = None
        #: (t_s, body rate resolved in Q0) per IMU sample, for the time-offset state's H_tau
        self._omega_q0: deque[tuple[float, np.ndarray]] = deque(maxlen=256)
        self.rel = RelativeEstimator(self.cfg.relative)
        self._tau_on = self.cfg.relative.estimate_time_offset
        self.target_filter = TargetCvFilter(self.cfg.target_filter)  # 4.3.1: CV filter on the target's GPS
        self.height = HeightEstimator(self.cfg.height_filter)  # (3.20)-(3.25), seeded by the first pad fix
        self._sm = StateMachine()
        self._wind = WindEstimator(v.mass_kg, self._drag, self.cfg.wind.tau_s, self.cfg.wind.max_wind_mps)
        self._hover = HoverThrustEstimator(ThrustMap.from_vehicle(v), v.hover_thrust_init, v.hover_thrust_tau_s)
        self._impact = ImpactDetector()  # guidance/impact.py: touchdown evidence in FINAL
        #: the autopilot flies the thrust this Lander commands (False: ArduPilot reading thrust as a climb
        #: rate, where the thrust-based impact evidence would compare the accelerometer with a thrust
        #: nobody flies); see set_thrust_flown
        self._thrust_flown = True
        self.envelope = envelope_of(v, self.cfg.feasibility.up_margin_mps2)  # steady airspeed at the tilt limit
        self._feas = FeasibilityMonitor(self.cfg.feasibility, self.envelope)
        self._reset_controllers()
        self._t_last_step: float | None = None
        #: (t_s, vehicle p_e, target p_e) the last active step used: its inertial estimates, for loggers
        self.step_inertial: tuple[float, np.ndarray, np.ndarray] | None = None
        #: the relative estimate (3.15) the last step used (predicted to its time), None before a pad fix
        self.step_relative: RelativeState | None = None
        self._last_cmd_thrust: float | None = None
        self._last_seen_s: float | None = None
        self._frames = 0
        self._detections = 0
        self._retries = 0
        self._status: dict[str, float] = {}

    # ------------------------------------------------------------------ inputs
    def on_attitude(self, s: AttitudeSample) -> None:
        if not _finite_time(s.t_s):
            return
        # Only what the history accepted: a rejected (e.g. future-stamped) sample must not
        # become the control attitude; the history itself recovers from such a sample.
        if self._att.add(s):
            self._last_att = s

    def on_imu(self, s: ImuSample) -> None:
        if not _finite_time(s.t_s):
            return
        acc = np.asarray(s.accel_q_mps2, dtype=float)
        gyr = np.asarray(s.gyro_q_radps, dtype=float)
        if acc.shape != (3,) or gyr.shape != (3,) or not (np.isfinite(acc).all() and np.isfinite(gyr).all()):
            return
        # The attitude as a matrix: four uses per IMU sample, no scipy Rotation built (estimation/rotations.py).
        R = self._att.matrix_at(s.t_s)
        if R is None:
            if self._last_att is None:
                return
            R = self._last_att.R_e_q.as_matrix()
        a_q0 = vehicle_accel_q0_from_imu(R, acc)
        psi_dot = yaw_rate_from_body_rates(R, gyr)
        self.rel.propagate(s.t_s, a_q0, psi_dot)
        if self._tau_on:
            self._omega_q0.append((float(s.t_s), _tilt(R) @ gyr))
        # a_q0[2] is vertical_accel_from_imu(R, acc) to the bit (same (R f)_z - g; Q0 only turns about z).
        self.height.propagate(s.t_s, float(a_q0[2]))
        if self._veh.t_s is not None:
            self._wind.update(s.t_s, R, acc, self._veh.at(s.t_s)[1])
        if self._last_imu is not None and self._last_cmd_thrust is not None and self._sm.active:
            # the impact's share first: the sample must not have moved the hover estimate it is judged by
            dt_imu = s.t_s - self._last_imu.t_s
            if self._thrust_flown:
                self._impact.add(s.t_s, dt_imu, float(acc[2]), thrust_specific_force_mps2(self._hover, self._last_cmd_thrust))
            self._hover.update(dt_imu, self._last_cmd_thrust, float(acc[2]))
        self._last_imu = s

    def on_nav(self, s: VehicleNavSample) -> None:
        p, v = np.asarray(s.p_e_m, dtype=float), np.asarray(s.v_e_mps, dtype=float)
        if not (_finite_time(s.t_s) and p.shape == (3,) and v.shape == (3,) and np.isfinite(p).all() and np.isfinite(v).all()):
            return
        if self._veh.t_s is None or s.t_s >= self._veh.t_s:
            self._veh = _Inertial(float(s.t_s), p.copy(), v.copy())

    def on_target_gps(self, s: TargetGpsSample) -> None:
        p = np.asarray(s.p_e_m, dtype=float)
        if not (_finite_time(s.t_s) and p.shape == (3,) and np.isfinite(p).all()):
            return
        if self._tgt.t_s is not None and s.t_s < self._tgt.t_s:
            return
        if s.v_e_mps is not None and np.isfinite(s.v_e_mps).all():
            v = np.asarray(s.v_e_mps, dtype=float)
        elif self._tgt.t_s is not None and s.t_s - self._tgt.t_s > 1e-3:
            v = (p - self._tgt.p_e) / (s.t_s - self._tgt.t_s)
        else:
            v = np.zeros(3)
        self._tgt = _Inertial(float(s.t_s), p.copy(), v)
        self.target_filter.on_gps(TargetGpsSample(s.t_s, p.copy(), None if s.v_e_mps is None else v))

    def on_baro(self, s: BaroSample) -> None:
        if _finite_time(s.t_s) and math.isfinite(s.alt_m):
            self._baro = s
            if self.height.initialised:  # only once the camera has tied the filter to the pad
                self.height.on_baro(s, float(self._veh.v_e[2]) if self._veh.t_s is not None else None)

    def on_range(self, s: RangeSample) -> None:
        if _finite_time(s.t_s):
            # consecutive readings at the sensor's minimum: one can be a false short echo (2.25), three
            # in a row at the landing's end are the deck within the blind zone (contact evidence)
            d = s.distance_m
            low = d is not None and math.isfinite(d) and (
                d <= s.min_m + 0.02 or d < self.cfg.tracking.touchdown_height_m + 0.05)
            self._range_low_n = self._range_low_n + 1 if low else 0
            if not low:
                self._range_low_since_s = None
            elif self._range_low_since_s is None:
                self._range_low_since_s = float(s.t_s)
            if d is not None and math.isfinite(d):  # a dropped ping neither starts nor ends the streak
                if d <= s.min_m + _OFF_SURFACE_M:
                    self._range_high.reset()
                else:
                    self._range_high.hit(float(s.t_s))
            self._range = s
            if self.height.initialised:
                R = self._att.matrix_at(s.t_s)
                if self.cfg.tracking.deck_edge_m > 0.0:
                    self._track_surface_below_pad(s, R)
                self.height.on_range(s, R)

    def on_landed_state(self, s: LandedStateSample) -> None:
        """The autopilot's own land detector (EXTENDED_SYS_STATE.landed_state): contact evidence."""
        if not _finite_time(s.t_s):
            return
        if s.landed_state == LANDED_ON_GROUND:
            prev = self._ap_landed_state
            if self._ap_on_ground_since is None or prev is None or prev.landed_state != LANDED_ON_GROUND:
                self._ap_on_ground_since = s.t_s
        else:
            self._ap_on_ground_since = None
        self._ap_landed_state = s

    def on_frame_detections(self, obs: PadObservation | FrameMiss) -> None:
        """A processed frame, stamped with its capture time; fused there (delayed fusion)."""
        self._frames += 1
        if isinstance(obs, FrameMiss) or not isinstance(obs, PadObservation):
            return
        if not _finite_time(obs.t_capture_s):
            return
        if self.rel.t_s is None:
            return  # no IMU yet: nothing to propagate with
        t_cap = obs.t_capture_s

        def v0() -> np.ndarray | None:
            """3.4 initialisation of the velocity states: only an (re-)initialisation reads it, so it
            is worked out then (the target filter's prediction is most of a frame's intake)."""
            R = self._att.matrix_at(t_cap)
            if R is None and self._last_att is not None:
                R = self._last_att.R_e_q
            if R is None or self._veh.t_s is None or self._tgt.t_s is None:
                return None
            _, vq = self._veh.at(t_cap)
            _, vt = self._target_at(t_cap)
            return relative_velocity_init_q0(yaw_of(R), vt, vq)
        if self._tau_on:
            tau = self.rel.time_offset_s
            obs = self._restamp(obs, tau)
            out = self.rel.on_observation(obs, v0, self._omega_at(obs.t_capture_s), tau)
        else:
            out = self.rel.on_observation(obs, v0)
        if out.accepted:
            self.height.on_pad_observation(obs)
            self._detections += 1
            self._last_seen_s = max(self._last_seen_s or -math.inf, float(obs.t_capture_s))

    def _restamp(self, obs: PadObservation, tau_s: float) -> PadObservation:
        """The frame at its estimated capture time t_s + tau, de-rotated with the attitude there.

        The tracker de-rotated the body-frame measurement with the attitude at the stamp t_s (the
        only time it knows); undo that and apply the tilt at t_s + tau, so a wrong stamp does not
        turn every measurement of a rocking vehicle by omega * error (thesis 4.2.3's rocking test).

        The restamped observation only feeds the relative and height filters here (it never leaves
        ``on_frame_detections``), which read its time, position and covariance: the pad's orientation
        ``R_q0_m`` is not re-de-rotated but dropped (None), since turning it (scipy ``from_matrix``
        and a product) cost more than the rest of the restamp and nothing read the result.  A future
        reader gets None, not an orientation de-rotated at the wrong instant.
        """
        t_f = float(obs.t_capture_s) + tau_s
        Ra, Rb = self._att.matrix_at(float(obs.t_capture_s)), self._att.matrix_at(t_f)
        if Ra is None or Rb is None:
            return PadObservation(t_f, obs.p_rel_q0_m, obs.cov_q0_m2, None, obs.n_tags, obs.frame_id)
        M = _tilt(Rb) @ _tilt(Ra).T  # Q0(t_s) tilt undone, Q0(t_f) tilt applied
        p = M @ np.asarray(obs.p_rel_q0_m, dtype=float)
        cov = M @ np.asarray(obs.cov_q0_m2, dtype=float) @ M.T
        return PadObservation(t_f, p, cov, None, obs.n_tags, obs.frame_id)

    def _omega_at(self, t_s: float) -> np.ndarray | None:
        """Body rate in Q0 from the IMU sample nearest ``t_s`` (None without one within 0.1 s)."""
        buf = self._omega_q0
        if not buf:
            return None
        ts = [b[0] for b in buf]
        i = bisect.bisect_left(ts, t_s)
        best = min((j for j in (i - 1, i) if 0 <= j < len(ts)), key=lambda j: abs(ts[j] - t_s))
        return buf[best][1] if abs(ts[best] - t_s) < 0.1 else None

    # ------------------------------------------------------------------ queries
    def attitude_at(self, t_s: float) -> Rotation | None:
        return self._att.at(t_s)

    def predict_p_rel_q0(self, t_s: float) -> np.ndarray | None:
        if not self.rel.initialised or self.rel.t_s is None:
            return None
        if self._last_seen_s is None or t_s - self._last_seen_s > 3.0 * self.cfg.tracking.loss_timeout_s:
            return None  # the prediction has drifted too far to centre a window on
        st = self.rel.predict(t_s)
        return None if st is None else st.p_rel_q0_m.copy()

    @property
    def phase(self) -> Phase:
        return self._sm.phase

    @property
    def transitions(self) -> list[tuple[float, Phase, Phase, str]]:
        return [tr.as_tuple() for tr in self._sm.history]

    def status(self) -> dict[str, float]:
        return dict(self._status)

    def can_start(self, t_s: float) -> tuple[bool, str]:
        st = self.cfg.start
        if self._sm.active:
            return False, f"already landing ({self._sm.phase.value})"
        if self._sm.phase == P.ABORT:
            return False, "aborting: holding at a safe height before handing back"
        if self._last_att is None:
            return False, "no attitude"
        if t_s - self._last_att.t_s > st.stale_attitude_s:
            return False, f"attitude stale ({t_s - self._last_att.t_s:.2f} s old)"
        if self._veh.t_s is None:
            return False, "no vehicle position"
        if t_s - self._veh.t_s > st.stale_nav_s:
            return False, f"vehicle position stale ({t_s - self._veh.t_s:.2f} s old)"
        if self._tgt.t_s is None:
            return False, "no target GPS"
        if t_s - self._tgt.t_s > st.stale_target_s:
            return False, f"target GPS stale ({t_s - self._tgt.t_s:.2f} s old)"
        if self._last_imu is None:
            return False, "no IMU"
        return True, "ready"

    # ------------------------------------------------------------------ commands
    def set_thrust_flown(self, flown: bool) -> None:
        """Whether the autopilot flies this Lander's thrust command (PX4; ArduPilot with GUID_OPTIONS
        bit 3) or its climb rate (ArduPilot's default reading): only the first gives the impact
        evidence (guidance/impact.py) a thrust to compare the accelerometer with."""
        self._thrust_flown = bool(flown)
        if not self._thrust_flown:
            self._impact.reset()

    def start(self, t_s: float) -> tuple[bool, str]:
        ok, why = self.can_start(t_s)
        if not ok:
            return False, why
        # a new landing: no thrust of ours is flying yet (after a LANDED the last one was 0), and no
        # impact from before it may count
        self._last_cmd_thrust = None
        self._impact.reset()
        if self._sm.phase == P.LANDED:
            self._sm.go(t_s, P.IDLE, "new landing requested after a touchdown")
        self._reset_controllers()
        self._feas.reset()
        self._retries = 0
        self._t_last_step = None
        R = self._last_att.R_e_q
        self._yaw_hold = yaw_of(R)
        p_q, v_q = self._veh.at(t_s)
        p_s, v_s = self._target_at(t_s)
        self._z_cmd_e = self.cfg.height.cruise_height_m if self.cfg.height.cruise_height_m > 0 else float(p_q[2])
        if self._pad_recent(t_s):
            self._enter_tracking(t_s, "pad in view at start")
            return True, self._sm.reason
        dist = float(np.hypot(*(p_s - p_q)[:2]))
        if dist <= self.cfg.rendezvous.handover_radius_m:
            self._sm.go(t_s, P.ACQUISITION, f"start: {dist:.1f} m from the target (<= {self.cfg.rendezvous.handover_radius_m:.0f} m)")
            self._acq.reset_search()
        else:
            self._rdv.adopt(self._solve(p_q, p_s, v_s), p_q)
            self._rdv.t_solved_s = t_s
            sol = self._rdv.solution
            self._sm.go(t_s, P.RENDEZVOUS, f"start: {dist:.1f} m from the target; {sol.reason}, t_r {sol.t_r_s:.1f} s")
        return True, self._sm.reason

    def abort(self, t_s: float, reason: str) -> None:
        if self._sm.phase in ACTIVE:
            self._enter_abort(t_s, reason or "abort requested")

    # ------------------------------------------------------------------ control step
    def step(self, t_s: float) -> Setpoint:
        dt = self._dt(t_s)
        ph = self._sm.phase
        if ph == P.IDLE:
            return self._passive(t_s, "idle")
        if self._last_att is None:
            return self._passive(t_s, "no attitude")
        if ph in ACTIVE:
            stale = self._stale_reason(t_s)
            if stale:
                self._enter_abort(t_s, stale)
        R = self._last_att.R_e_q
        psi = yaw_of(R)
        p_q, v_q = self._veh.at(t_s)
        p_s, v_s = self._target_at(t_s)
        self.step_inertial = (t_s, p_q.copy(), p_s.copy())  # what this step flew on (for loggers; no recompute)
        # The relative estimate at the control instant: the filter's prediction from its last IMU
        # sample, that sample's inputs held (as the height filter is read, _height_above_pad).  Only
        # the IMU stream advances the filters: a control step is a query, not a measurement (it once
        # fed the last IMU sample again, which also re-fed it to the wind and hover estimators).
        rel = self._rel_at(t_s)
        self.step_relative = rel  # what this step flew on (for loggers; no recompute)
        self._status = {"t_s": t_s}
        if self._sm.phase in ACTIVE and self._sm.phase != P.FINAL:  # FINAL is blind on the deck: finish it
            beyond = self._feas.update(t_s, v_s, self._wind_e())  # guidance/feasibility.py: fail fast
            if beyond and self._sm.phase in (P.RENDEZVOUS, P.ACQUISITION):  # tracking the pad: it keeps up
                self._enter_abort(t_s, beyond)
            self._status["airspeed_needed_mps"] = float(self._feas.required_mps or 0.0)

        ph = self._sm.phase
        if ph == P.RENDEZVOUS:
            sp = self._step_rendezvous(t_s, dt, psi, p_q, v_q, p_s, v_s)
        elif ph == P.ACQUISITION:
            sp = self._step_acquisition(t_s, dt, psi, p_q, v_q, p_s, v_s)
        elif ph in (P.TRACKING, P.DESCENT, P.FINAL):
            sp = self._step_relative(t_s, dt, psi, p_q, v_q, v_s, rel)
        elif ph == P.ABORT:
            sp = self._step_abort(t_s, dt, psi, p_q, v_q)
        elif ph == P.LANDED:
            sp = self._setpoint(t_s, 0.0, 0.0, 0.0, psi, "landed: motors idle", thrust_override=0.0)
        else:
            sp = self._passive(t_s, ph.value.lower())
        self._status.update(
            {
                "phase_time_s": self._sm.time_in_phase(t_s),
                "hover_thrust": self._hover.hover,
                "thrust_norm": sp.thrust_norm,
                "roll_deg": math.degrees(sp.roll_rad),
                "pitch_deg": math.degrees(sp.pitch_rad),
                "frames": float(self._frames),
                "detections": float(self._detections),
                "rel_accepted": float(self.rel.n_accepted),
                "rel_rejected": float(self.rel.n_rejected),
                "rel_too_new": float(self.rel.n_too_new),  # camera stamps ahead of the IMU: a clock fault
                "rel_reinit": float(self.rel.n_reinit),
                "rel_longest_rejection_s": float(self.rel.longest_rejection_s),  # vision locked out this long
                "time_offset_s": float(self.rel.time_offset_s),  # camera stamp -> capture, estimated
                "time_offset_sigma_s": float(self.rel.time_offset_sigma_s),
                "retries": float(self._retries),
                "wind_x_mps": float(self._wind.wind_e[0]),
                "wind_y_mps": float(self._wind.wind_e[1]),
                # for the operator's status line (companion/status_wire.py): GPS / baro height above the target
                "height_above_target_m": float(p_q[2] - p_s[2]),
            }
        )
        if self._last_seen_s is not None:  # how long ago the camera last saw the pad (absent: never)
            self._status["pad_seen_age_s"] = float(t_s - self._last_seen_s)
        if rel is not None:
            self._status.update(
                {"rel_x_m": float(rel.p_rel_q0_m[0]), "rel_y_m": float(rel.p_rel_q0_m[1]), "rel_z_m": float(rel.p_rel_q0_m[2]),
                 "rel_vx_mps": float(rel.v_rel_q0_mps[0]), "rel_vy_mps": float(rel.v_rel_q0_mps[1])}
            )
        return sp

    # ------------------------------------------------------------------ stages
    def _step_rendezvous(self, t_s, dt, psi, p_q, v_q, p_s, v_s) -> Setpoint:
        r = self.cfg.rendezvous
        dist = float(np.hypot(*(p_s - p_q)[:2]))
        if self._pad_recent(t_s):
            self._enter_tracking(t_s, "pad seen during the approach")
            return self._step_relative(t_s, dt, psi, p_q, v_q, v_s, self.step_relative)
        self._rdv.v_m_mps = self._approach_speed(v_s)
        if self._rdv.maybe_resolve(t_s, p_q, p_s, v_s):
            self._status["rendezvous_recomputed"] = 1.0
        ttg = self._rdv.time_to_go(t_s, p_q, v_q)
        if dist <= r.handover_radius_m or (self._rdv.solution.feasible and ttg < r.min_time_to_go_s):
            why = (f"{dist:.1f} m from the target GPS (<= {r.handover_radius_m:.0f} m)" if dist <= r.handover_radius_m
                   else f"time to rendezvous {ttg:.1f} s < {r.min_time_to_go_s:.1f} s")
            self._to_acquisition_from_rendezvous(t_s, why)
            return self._step_acquisition(t_s, dt, psi, p_q, v_q, p_s, v_s)
        if not self._rdv.solution.feasible:
            # Pursuit: fly at v_m straight at the target's current position (re-aimed every step).
            sol = self._solve(p_q, p_s, v_s)
            self._rdv.solution = sol
            self._rdv.p0_e = p_q[:2].copy()
        u_e = self._rdv.update(dt, p_q, v_q, self._wind_e())
        self._status.update({"dist_to_target_m": dist, "time_to_go_s": ttg, "e_along_track_mps": self._rdv.last_e_at_rate,
                             "e_cross_track_m": self._rdv.last_e_ct, "heading_deg": math.degrees(self._rdv.solution.heading_rad),
                             "v_m_mps": self._rdv.v_m})
        u_q0 = rot2_apply(psi, float(u_e[0]), float(u_e[1]))  # (3.10)
        return self._hold_height_e(t_s, dt, psi, u_q0, p_q, v_q, self._sm.reason)

    def _step_acquisition(self, t_s, dt, psi, p_q, v_q, p_s, v_s) -> Setpoint:
        a = self.cfg.acquisition
        if self._pad_recent(t_s):
            self._enter_tracking(t_s, "pad acquired")
            return self._step_relative(t_s, dt, psi, p_q, v_q, v_s, self.step_relative)
        dist = float(np.hypot(*(p_s - p_q)[:2]))
        if dist > a.rendezvous_again_m:
            self._acq_to_rendezvous(t_s, p_q, p_s, v_s, dist)
            return self._step_rendezvous(t_s, dt, psi, p_q, v_q, p_s, v_s)
        height = p_q[2] - p_s[2]
        ref_dist = float(np.hypot(*(p_s[:2] + self._search_offset - p_q[:2])))
        self._search_offset = self._acq.search_offset(dt, ref_dist, height)
        offset = self._search_offset
        if self.cfg.tracking.view_offset_fraction > 0:  # look for the pad from where the leaning camera sees it
            offset = offset - rot2(psi).T @ self._view_reference_q0(height, v_s, psi)
        u_e, e = self._acq.update(dt, p_q, v_q, p_s, v_s, offset, self._wind_e())
        self._status.update({"dist_to_target_m": dist, "e_acq_x_m": float(e[0]), "e_acq_y_m": float(e[1]),
                             "searching": float(self._acq.searching)})
        u_q0 = rot2_apply(psi, float(u_e[0]), float(u_e[1]))  # (3.14)
        reason = self._sm.reason + ("; searching" if self._acq.searching else "")
        return self._hold_height_e(t_s, dt, psi, u_q0, p_q, v_q, reason)

    def _step_relative(self, t_s, dt, psi, p_q, v_q, v_s, rel) -> Setpoint:
        tr = self.cfg.tracking
        ph = self._sm.phase
        if rel is None:
            self._enter_acquisition(t_s, "relative estimate missing", climb=False)
            return self._step_acquisition(t_s, dt, psi, p_q, v_q, *self._target_at(t_s))
        h, dh = self._height_above_pad(t_s, rel)  # CG height above the pad
        p_r = rel.p_rel_q0_m
        if tr.view_offset_fraction > 0:  # guidance/view.py: regulate P_r to the view reference, not 0
            p_r = p_r.copy()
            p_r[:2] -= self._view_reference_q0(h, v_s, psi)
        err = float(np.hypot(p_r[0], p_r[1]))
        lost = self._last_seen_s is None or (t_s - self._last_seen_s) > tr.loss_timeout_s
        if lost and ph == P.DESCENT and t_s < self._go_around_grace_until_s:
            lost = False  # climbing back from a go-around below the blind height: the pad returns on the way up
        on_surface = ph == P.DESCENT and self._at_contact_range(t_s)
        # at the minimum for _ON_SURFACE_S: longer than a descent takes through the sonar's last few cm
        # (at the minimum the feet are within ~8 cm of the surface): on it, or hovering right over it
        long_on_surface = (on_surface and self._range_low_since_s is not None
                           and t_s - self._range_low_since_s >= _ON_SURFACE_S)
        # ... or it met the surface: the impact (guidance/impact.py).  DESCENT's frozen ramp, its command
        # 0.2 m above a vehicle that reached the deck, lifted mismatch_drag_double seed 1 off again
        # 0.02 s after contact, long before the 0.3 s; without contact it hovers there as before (and
        # re-aligns, or counts the pad lost), not committed to a landing off-centre.  With an impact
        # FINAL's own impact evidence (the same window) lands it in this same step: it is on the deck,
        # so FINAL's go-around and deck-edge checks are not what it needs.
        impact_dv = self._impact_dv(t_s) if on_surface and tr.touchdown_confirm == "contact" else None
        impact = impact_dv is not None
        if on_surface and (lost or long_on_surface or impact):
            # The pad left the view with a surface right under the feet (a short-range rangefinder at its
            # minimum, whatever the height estimate says): the vehicle is at the deck, maybe on it (a gust,
            # or a height estimate too high, took it down before the gate let it into FINAL).  Climbing 5 m
            # to re-acquire would lift it off the deck it may sit on (campaign_strong_wind seed 3 did, 1 s
            # after contact): finish as FINAL, whose touchdown evidence (or its timeout on a surface)
            # decides, and whose go-around is off with the sonar at its minimum.
            what = (f"pad out of view at {h:.2f} m" if lost else
                    f"an impact ({impact_dv:.2f} m/s) in DESCENT at {h:.2f} m" if impact and not long_on_surface
                    else f"in DESCENT at {h:.2f} m")
            self._sm.go(t_s, P.FINAL, f"{what} with the rangefinder at its minimum "
                                      f"{self._range.min_m:.2f} m: final descent onto the surface under the feet")
            self._touch_s = None
            self._final_range_min = True
            self._start_final_surface_reference()
            # from where the vehicle is: a go-around's climb target (zigzag_hard: 1.8 m, set 0.3 s before
            # at the deck) would otherwise lift it off the surface it was just found on
            self._h_cmd = min(self._h_cmd, h)
            ph = P.FINAL
            lost = False
        if lost and ph in (P.TRACKING, P.DESCENT):
            # Lost: back to acquisition.  Below the re-acquisition height climb there first (the
            # footprint is too small to find the pad again from low); a loss below
            # ``lost_low_height_m`` (the thesis's outdoor failure) counts against the retry limit.
            if h < tr.lost_low_height_m:
                self._retries += 1
                if self._retries > tr.max_retries:
                    self._enter_abort(t_s, f"pad lost low ({h:.1f} m) {self._retries} times (retry limit {tr.max_retries})")
                    return self._step_abort(t_s, dt, psi, p_q, v_q)
                why = (f"pad lost low at {h:.1f} m: climbing to {tr.reacquire_height_m:.1f} m to re-acquire "
                       f"(retry {self._retries}/{tr.max_retries})")
            else:
                why = f"pad lost at {h:.1f} m for > {tr.loss_timeout_s:.1f} s"
                if h < tr.reacquire_height_m:
                    why += f": climbing to {tr.reacquire_height_m:.1f} m"
            self._enter_acquisition(t_s, why, climb=True, h_now=h)
            return self._step_acquisition(t_s, dt, psi, p_q, v_q, *self._target_at(t_s))

        # The descent gate's error: the current one, or (descent_gate 'contact') the one predicted at
        # contact below low_height_m (guidance.tracking.predicted_contact_error_m).
        gate_err = err
        if tr.descent_gate == "contact":
            e_c = predicted_contact_error_m(rel, p_r, h, tr)
            self._status["contact_err_m"] = e_c
            if h < tr.low_height_m:
                # the error now AND the one predicted at contact: a (noisy) acceleration state must
                # not predict a return that lets the vehicle commit while off-centre
                gate_err = max(err, e_c)
        if ph == P.TRACKING and err < tr.descent_error_m:
            self._sm.go(t_s, P.DESCENT, f"aligned: horizontal error {err:.2f} m < {tr.descent_error_m:.2f} m, descending")
            self._ramp.z_cmd_m = self._h_cmd
            ph = P.DESCENT
        a_ff = 0.0  # the descent profile's acceleration feed-forward (guidance/descent_profile.py)
        prof = self._profile
        floor = self._range.min_m if self._range is not None else 0.0  # where the profile's flare ends
        fix_age = math.inf if self._last_seen_s is None else t_s - self._last_seen_s
        stale_fix = tr.descent_fix_max_age_s > 0.0 and fix_age > tr.descent_fix_max_age_s
        # after a go-around nothing descends again before a fix taken since (not on the prediction that drifted)
        fix_since_ga = self._go_around_s is None or (self._last_seen_s is not None and self._last_seen_s > self._go_around_s)
        if ph == P.DESCENT:
            # Without a fresh fix the ramp holds (an infinite error freezes it): a pad that left the view
            # low is re-found by holding, or counted lost, never chased down on the prediction.
            hold = stale_fix or not fix_since_ga
            rate = prof.rate_mps(h, floor) if prof.on and h < tr.low_height_m else tr.descent_rate_mps
            self._h_cmd = self._ramp.update(dt, math.inf if hold else gate_err, rate_mps=rate, height_m=h)
            self._dh_cmd = 0.0 if self._ramp.frozen else -rate
            if prof.on and not self._ramp.frozen and h < prof.flare_top_m(floor) and self._h_cmd <= h + 0.05:
                # in the flare, velocity mode: the command follows the vehicle (no P push from a ramp
                # that ran ahead of it, which carried the band's rate into the deck); the rate and the
                # flare's deceleration are the loop's reference.  Not while the command is above the
                # vehicle: a go-around's climb must not be cancelled by the next fix.
                self._ramp.z_cmd_m = self._h_cmd = h
                a_ff = prof.accel_ff_mps2(h, -dh, floor)
            # 'contact': going blind is the commitment; only while the error predicted at contact is small,
            # on a fresh fix, and with the height command down at the vehicle (after a go-around's climb
            # the ramp must have come back down first: FINAL lowers the command from where it is)
            fresh = not hold and self._h_cmd <= h + 0.1
            if h < tr.blind_height_m and fresh and (tr.descent_gate != "contact" or gate_err < self._ramp.threshold(h)):
                self._sm.go(t_s, P.FINAL, f"below {tr.blind_height_m:.2f} m: blind final descent on prediction")
                self._touch_s = None  # a stall timer from an earlier FINAL must not carry over
                self._final_range_min = False  # nor the rangefinder's "surface under the feet"
                self._start_final_surface_reference()
                ph = P.FINAL
        if ph == P.FINAL:
            # Blind: keep descending on the prediction with the same control laws (thesis 3.4).  No
            # freezing here: hovering blind near the deck lets the prediction drift and the height
            # loop sag into the deck.
            rate = prof.rate_mps(h, floor) if prof.on else tr.final_descent_rate_mps
            self._h_cmd -= rate * dt
            self._dh_cmd = -rate
            if prof.on and h < prof.flare_top_m(floor) and self._h_cmd <= h + 0.05:
                self._h_cmd = h  # in the flare, velocity mode (as in DESCENT)
                a_ff = prof.accel_ff_mps2(h, -dh, floor)
            if self._range_at_min(t_s):
                self._final_range_min = True  # latched for this FINAL (see _go_around_reason)
            self._unlatch_if_off_surface(t_s)
            evidence = self._touched_down(t_s, h, dh)
            if evidence:
                self._sm.go(t_s, P.LANDED, f"touched down ({evidence})")
                return self._setpoint(t_s, 0.0, 0.0, 0.0, psi, self._sm.reason, thrust_override=0.0)
            why_ga = self._go_around_reason(t_s, rel, p_r, err, h)
            if why_ga:
                return self._go_around(t_s, dt, psi, p_q, v_q, v_s, rel, h, why_ga)
            if self._sm.time_in_phase(t_s) > tr.final_timeout_s and self._final_range_min:
                # final_timeout_s of descending with a surface under the feet and no stall confirmed (a
                # heaving deck, a climb-rate estimate that never settles): the vehicle is on it.  Climbing
                # away to re-acquire would take off from the deck; cut as any touchdown.
                self._sm.go(t_s, P.LANDED, f"touched down (final descent {tr.final_timeout_s:.0f} s with the "
                                           f"rangefinder at its minimum, no stall confirmed; predicted height {h:.2f} m)")
                return self._setpoint(t_s, 0.0, 0.0, 0.0, psi, self._sm.reason, thrust_override=0.0)
            if self._sm.time_in_phase(t_s) > tr.final_timeout_s:
                self._retries += 1
                if self._retries > tr.max_retries:
                    self._enter_abort(t_s, "final descent never touched down (retry limit)")
                    return self._step_abort(t_s, dt, psi, p_q, v_q)
                self._enter_acquisition(t_s, f"no touchdown after {tr.final_timeout_s:.0f} s of final descent: re-acquire", climb=True, h_now=h)
                return self._step_acquisition(t_s, dt, psi, p_q, v_q, *self._target_at(t_s))
        if ph == P.TRACKING:
            self._dh_cmd = 0.0

        u_q0 = self._trk.update(dt, p_r, rel.v_rel_q0_mps, v_s, psi, self._wind_e(),
                                a_target_q0=rel.accel_bias_q0_mps2 if self.cfg.relative.target_model == "singer" else None)  # (3.16)-(3.18)
        a_z = self._hctl.update(dt, self._h_cmd, h, self._dh_cmd, dh, accel_ff_mps2=a_ff)
        self._status.update({"height_m": h, "height_cmd_m": self._h_cmd, "horiz_err_m": err,
                             "descent_frozen": float(self._ramp.frozen and ph == P.DESCENT)})
        reason = self._sm.reason
        if ph == P.DESCENT and self._ramp.frozen:
            if stale_fix:
                reason = f"descent frozen: no pad fix for {fix_age:.2f} s (> {tr.descent_fix_max_age_s:.2f} s)"
            else:
                what = "predicted error at contact" if gate_err is not err else "horizontal error"
                reason = f"descent frozen: {what} {gate_err:.2f} m >= {self._ramp.threshold(h):.2f} m"
        climb = self._hctl.climb_rate(self._h_cmd, h, self._dh_cmd, self._pad_climb_rate(t_s))
        return self._setpoint(t_s, u_q0[0], u_q0[1], a_z, psi, reason, climb_rate=climb)

    def _go_around_reason(self, t_s: float, rel: RelativeState, p_r: np.ndarray, err: float, h: float) -> str:
        """Why the blind final descent must not continue ('' = it may): the deck is not where it will land.

        - ``go_around_error_m``: |e| + k sigma above it, with e the estimated horizontal error now and
          sigma the estimate's own horizontal std, which grows while blind: the vehicle is drifting off
          the deck (a target that brakes or turns under it).  The error *now*, not the one predicted at
          contact: near the deck the velocity and acceleration states are noisy (3 cm of vision noise at
          0.5 m), and the prediction went around landings that were 5 cm off (synthetic stop_and_go_mild);
        - ``touchdown_confirm: contact``: the predicted height is ``touchdown_miss_m`` below the deck with
          no contact: the deck is not under the vehicle.
        Only before any contact evidence (a stall in progress is a landing, not a drift).
        """
        tr = self.cfg.tracking
        if self._touch_s is not None:
            return ""
        # Once the rangefinder has read its minimum in this FINAL, a surface is right under the feet: the
        # vehicle is landing, and climbing away would lift it off the deck it may already sit on (a
        # real-time landing climbed 1.6 m off the deck while the stall was not yet confirmed).  Latched:
        # a dropped ping on the deck must not re-arm the go-around.
        if self._range_at_min(t_s):
            self._final_range_min = True
        self._unlatch_if_off_surface(t_s)
        if tr.deck_edge_m > 0.0 and self._past_deck_edge(t_s):
            # Before the latch: the surface that was under the feet is not any more (zigzag_hard seed 2:
            # the sonar at its minimum over the deck's edge for ~0.15 s latched it, then read the ground
            # 0.3 m below the pad, and the vehicle landed on the ground 1.6 m off with the go-around off).
            # A stall in progress (above) still wins: a vehicle sitting on the deck is not lifted off it.
            self._final_range_min = False
            return (f"rangefinder puts the surface {self._below_pad_m:.2f} m below the pad at {h:.2f} m: "
                    f"past the deck's edge")
        if self._final_range_min:
            return ""
        if tr.go_around_error_m > 0.0:
            e = err
            sig = float(np.max(rel.pos_sigma_m[:2]))
            if tr.go_around_sigma_k > 0.0:
                e += tr.go_around_sigma_k * sig if math.isfinite(sig) else math.inf  # no sigma: assume the worst
            if e > tr.go_around_error_m:
                return f"horizontal error {e:.2f} m > {tr.go_around_error_m:.2f} m at {h:.2f} m"
        if tr.final_view_floor_m > 0.0 and h > tr.final_view_floor_m:
            # Above its floor the pad is in a centred camera's view (docs/vision.md): no fix for longer
            # than a frame gap or two means it left the view, so the vehicle is off-centre or leaning
            # hard (a target braking or turning under it).  The estimate, fed no fixes, cannot see that
            # drift (zigzag_hard: 1.7-2.4 s blind, contact on the ground 1.6-2.9 m off the pad).
            age = math.inf if self._last_seen_s is None else t_s - self._last_seen_s
            max_age = tr.descent_fix_max_age_s if tr.descent_fix_max_age_s > 0.0 else 0.3
            if age > max_age:
                return (f"pad out of view for {age:.2f} s at {h:.2f} m, above the view floor "
                        f"{tr.final_view_floor_m:.2f} m: not over the pad")
        if tr.touchdown_confirm == "contact" and h < tr.touchdown_height_m - tr.touchdown_miss_m:
            return f"no contact {tr.touchdown_miss_m:.2f} m below the predicted deck"
        return ""

    def _track_surface_below_pad(self, s: RangeSample, R_e_q: np.ndarray | None) -> None:
        """``tracking.deck_edge_m``: how far below the pad the rangefinder puts the surface under the
        vehicle, ``d cos(tilt) - h`` with h the height filter's CG height above the pad *before* this
        reading is fused; a streak of readings beyond the threshold is the evidence (``_past_deck_edge``).

        Over the deck the sonar sees the pad's own surface (about 0 m below it); past the edge of a
        raised deck it sees the ground (the deck's height below it).  zigzag_hard (0.3 m deck): the
        reading jumped 0.25 -> 0.53 m at 0.19 m while the blind estimate still put the pad 0.11 m
        away; the height filter refused the jump (NIS) and the vehicle touched the ground 3 s later,
        4.7 m from the pad."""
        d = s.distance_m
        if d is None or not math.isfinite(d):
            return  # a dropped ping neither starts nor ends the streak
        if d <= s.min_m + 0.02 or d >= s.max_m - 0.02 or self.cfg.height_source != "height_filter":
            self._below_pad.reset()  # at the minimum a surface is right there; at the maximum no echo
            return
        if self._sm.phase != P.FINAL or R_e_q is None:
            return  # evidence only in FINAL, from its reference; no attitude: no tilt correction, skip
        st = self.height.predict(s.t_s)
        if st is None or not math.isfinite(st.z_m):
            return
        tilt_cos = float(np.clip(np.asarray(R_e_q)[2, 2], 0.0, 1.0))
        below = float(d) * tilt_cos - float(st.z_m) - self._b_sonar_ref_m
        if below > self.cfg.tracking.deck_edge_m:
            self._below_pad_m = below
            self._below_pad.hit(float(s.t_s))
        else:
            self._below_pad.reset()

    def _past_deck_edge(self, t_s: float) -> bool:
        return self._below_pad.held(t_s, _DECK_EDGE_S, 3)

    def _start_final_surface_reference(self) -> None:
        """At FINAL's start (the pad just in view, the vehicle over it): the sonar's offset b_sonar as
        the reading "at the pad's level" (a sonar mounted off the CG, the pad's thickness, the camera
        height's error), and no deck-edge streak from before.  A reference taken later would follow
        the edge itself: the height filter captures a confirmed new sonar level into b_sonar."""
        st = self.height.state if self.height.initialised else None
        self._b_sonar_ref_m = float(st.b_sonar_m) if st is not None and math.isfinite(st.b_sonar_m) else 0.0
        self._below_pad.reset()

    def _off_surface(self, t_s: float) -> bool:
        """The rangefinder clearly above its minimum (``_OFF_SURFACE_M``) on every reading for
        ``_OFF_SURFACE_S``, the last fresh: whatever surface was under the feet is not any more."""
        return self._range_high.held(t_s, _OFF_SURFACE_S, 5)

    def _unlatch_if_off_surface(self, t_s: float) -> None:
        """Clear FINAL's "surface under the feet" latch once the rangefinder says the vehicle left it.

        The latch stops the go-around (no climbing off a deck the vehicle may sit on) and makes the
        FINAL timeout a touchdown.  Held after the vehicle climbed away it did both in the air:
        zigzag_hard (go_around_sigma_k 2) went FINAL at the deck edge just after a go-around, climbed
        to 1.1 m, drifted 17 m blind with the go-around off, and was "touched down" by the timeout
        on the ground 17 m from the pad."""
        if self._final_range_min and self._off_surface(t_s):
            self._final_range_min = False

    def _at_contact_range(self, t_s: float) -> bool:
        """The rangefinder at its minimum (:meth:`_range_at_min`), and that minimum short enough to tell
        contact (``rangefinder_contact_max_m``): the surface within centimetres of the feet."""
        return self._range_at_min(t_s) and self._range is not None and \
            self._range.min_m <= self.cfg.tracking.rangefinder_contact_max_m

    def _impact_dv(self, t_s: float) -> float | None:
        """The impact's velocity change (guidance/impact.py) if ``impact_dv_mps`` is on and it reaches
        it, else None; the callers add where it counts (the surface within contact range)."""
        th = self.cfg.tracking.impact_dv_mps
        if th <= 0.0:
            return None
        dv = self._impact.dv_mps(t_s)
        return dv if dv >= th else None

    def _range_at_min(self, t_s: float) -> bool:
        """Three rangefinder readings in a row at the sensor's minimum, the last fresh: a surface within min_m."""
        rng = self._range
        return (rng is not None and rng.distance_m is not None and self._range_low_n >= 3
                and t_s - rng.t_s < 0.3 and float(rng.distance_m) <= rng.min_m + 0.02)

    def _go_around(self, t_s, dt, psi, p_q, v_q, v_s, rel, h: float, why: str) -> Setpoint:
        """FINAL -> DESCENT, climbing to max(h, blind height) + go_around_climb_m to re-align with the pad
        in view; counts against the retry limit like a low loss."""
        tr = self.cfg.tracking
        self._retries += 1
        if self._retries > tr.max_retries:
            self._enter_abort(t_s, f"go-around: {why} ({self._retries} retries, limit {tr.max_retries})")
            return self._step_abort(t_s, dt, psi, p_q, v_q)
        h_to = max(h, tr.blind_height_m) + tr.go_around_climb_m
        self._go_around_s = t_s
        # while climbing back the pad may still be out of view: no "lost" until it had time to return
        self._go_around_grace_until_s = t_s + min(10.0, (h_to - h) / tr.descent_rate_mps + tr.loss_timeout_s)
        self._h_cmd = h_to
        self._dh_cmd = 0.0
        self._ramp = DescentRamp(tr, h_to)
        self._touch_s = None
        self._sm.go(t_s, P.DESCENT, f"go-around: {why}; climbing to {h_to:.1f} m (retry {self._retries}/{tr.max_retries})")
        return self._step_relative(t_s, dt, psi, p_q, v_q, v_s, rel)

    def _step_abort(self, t_s, dt, psi, p_q, v_q) -> Setpoint:
        ab = self.cfg.abort
        e = self._abort_p_e[:2] - p_q[:2]
        u_e = ab.k_p * e - ab.k_d * v_q[:2]
        u_q0 = rot2_apply(psi, float(u_e[0]), float(u_e[1]))
        near = abs(self._z_cmd_e - p_q[2]) < 1.0
        if near and self._abort_reached_s is None:
            self._abort_reached_s = t_s
        if self._abort_reached_s is not None and t_s - self._abort_reached_s >= ab.hold_s:
            self._sm.go(t_s, P.IDLE, f"aborted ({self._abort_reason}); held {ab.hold_s:.0f} s at {p_q[2]:.1f} m, handing back")
            return self._passive(t_s, self._sm.reason)
        return self._hold_height_e(t_s, dt, psi, u_q0, p_q, v_q, f"abort: {self._abort_reason}; holding at a safe height")

    # ------------------------------------------------------------------ transitions
    def _enter_tracking(self, t_s: float, why: str) -> None:
        """Inertial -> relative: rotate the integrators into Q0 (3.19), take the current height."""
        psi = yaw_of(self._last_att.R_e_q)
        acc_e = self._inertial_integral_effort()
        self._trk.pid.set_integral(rotate_integrator(acc_e, psi, True) / max(self._trk.pid.k_i, 1e-9))
        self._trk.reset_filters()
        self._sm.go(t_s, P.TRACKING, why)
        st = self._rel_at(t_s)
        self._h_cmd = -float(st.p_rel_q0_m[2]) if st is not None else self.cfg.tracking.tracking_height_m
        self._dh_cmd = 0.0
        self._ramp = DescentRamp(self.cfg.tracking, self._h_cmd)

    def _enter_acquisition(self, t_s: float, why: str, climb: bool, h_now: float | None = None) -> None:
        """Relative -> inertial: rotate the integrator back to E (3.19)."""
        psi = yaw_of(self._last_att.R_e_q)
        acc_e = rotate_integrator(self._trk.pid.integral_effort(), psi, False)
        self._acq.pid.set_integral(acc_e / max(self._acq.pid.k_i, 1e-9))
        self._acq.reset_search()
        self._search_offset = np.zeros(2)
        p_q, _ = self._veh.at(t_s)
        if climb and h_now is not None:
            self._z_cmd_e = p_q[2] + max(0.0, self.cfg.tracking.reacquire_height_m - h_now)
        else:
            self._z_cmd_e = p_q[2]
        self._sm.go(t_s, P.ACQUISITION, why)

    def _to_acquisition_from_rendezvous(self, t_s: float, why: str) -> None:
        acc_e = self._rdv.integrator_accel_e()
        self._acq.pid.set_integral(acc_e / max(self._acq.pid.k_i, 1e-9))
        self._acq.reset_search()
        self._search_offset = np.zeros(2)
        self._sm.go(t_s, P.ACQUISITION, why)

    def _acq_to_rendezvous(self, t_s, p_q, p_s, v_s, dist) -> None:
        acc_e = self._acq.pid.integral_effort()
        self._rdv = RendezvousController(self.cfg.rendezvous, self.cfg.vehicle.mass_kg, self._drag)
        self._rdv.adopt(self._solve(p_q, p_s, v_s), p_q)
        self._rdv.t_solved_s = t_s
        self._rdv.seed_from_accel_e(acc_e)
        self._sm.go(t_s, P.RENDEZVOUS, f"target {dist:.0f} m away: new rendezvous ({self._rdv.solution.reason})")

    def _enter_abort(self, t_s: float, reason: str) -> None:
        p_q, _ = self._veh.at(t_s)
        self._abort_reason = reason
        self._abort_p_e = p_q.copy()
        self._abort_reached_s = None
        self._z_cmd_e = max(p_q[2], self.cfg.abort.safe_height_m)
        self._sm.go(t_s, P.ABORT, reason)

    # ------------------------------------------------------------------ helpers
    def _reset_controllers(self) -> None:
        c = self.cfg
        m = c.vehicle.mass_kg
        self._rdv = RendezvousController(c.rendezvous, m, self._drag)
        self._acq = AcquisitionController(c.acquisition, m, self._drag)
        self._trk = TrackingController(c.tracking, m, self._drag)
        self._hctl = HeightController(c.height)
        self._profile = DescentProfile.from_params(c.tracking)
        self._ramp = DescentRamp(c.tracking, c.tracking.tracking_height_m)
        self._search_offset = np.zeros(2)
        self._z_cmd_e = c.height.cruise_height_m
        self._h_cmd = c.tracking.tracking_height_m
        self._dh_cmd = 0.0
        self._yaw_hold = 0.0
        self._abort_reason = ""
        self._abort_p_e = np.zeros(3)
        self._abort_reached_s: float | None = None
        self._touch_s: float | None = None
        self._go_around_s: float | None = None
        self._go_around_grace_until_s = -math.inf

    def _target_at(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Target position / velocity: the CV filter (4.3.1) when it has a state, else the last report."""
        st = self.target_filter.predict(t_s)
        if st is not None and np.isfinite(st.p_e_m).all() and np.isfinite(st.v_e_mps).all():
            return np.asarray(st.p_e_m, dtype=float), np.asarray(st.v_e_mps, dtype=float)
        return self._tgt.at(t_s)

    def _rel_at(self, t_s: float) -> RelativeState | None:
        """The relative estimate predicted to ``t_s`` (its state if ``t_s`` is not ahead of it), None before a fix."""
        return self.rel.predict(t_s) if self.rel.initialised else None

    def _height_above_pad(self, t_s: float, rel) -> tuple[float, float]:
        """(h, dh): the height filter when configured and tied to the pad, else -P_r z."""
        if self.cfg.height_source == "height_filter" and self.height.initialised:
            st = self.height.predict(t_s)
            if st is not None and math.isfinite(st.z_m) and math.isfinite(st.dz_mps):
                return float(st.z_m), float(st.dz_mps)
        return -float(rel.p_rel_q0_m[2]), -float(rel.v_rel_q0_mps[2])

    def _pad_climb_rate(self, t_s: float) -> float:
        """The pad's vertical velocity the height filter carries (a heaving deck), 0 without it."""
        if self.height.cfg.n_states == 5 and self.cfg.height_source == "height_filter" and self.height.initialised:
            st = self.height.predict(t_s)
            if st is not None and math.isfinite(st.v_deck_mps):
                return float(st.v_deck_mps)
        return 0.0

    def _wind_e(self) -> np.ndarray | None:
        return self._wind.wind_e if (self.cfg.wind.enabled and self._wind.n > 0) else None

    def _inertial_integral_effort(self) -> np.ndarray:
        if self._sm.phase == P.RENDEZVOUS:
            return self._rdv.integrator_accel_e()
        return self._acq.pid.integral_effort()

    def _solve(self, p_q, p_s, v_s):
        from guidance.rendezvous import solve_rendezvous

        self._rdv.v_m_mps = self._approach_speed(v_s)
        return solve_rendezvous(p_q, p_s, v_s, self._rdv.v_m)

    def _view_reference_q0(self, h: float, v_s: np.ndarray | None, psi: float) -> np.ndarray:
        """P_r reference that keeps the pad in a body-fixed camera's view in a wind (guidance/view.py)."""
        tr = self.cfg.tracking
        if v_s is None:
            return np.zeros(2)
        w = self._wind_e()
        ax, ay = float(v_s[0]), float(v_s[1])
        if w is not None:
            ax, ay = ax - float(w[0]), ay - float(w[1])
        f = tilted_drag_feedforward((ax, ay), self._drag, self.cfg.vehicle.mass_kg)
        u_f = rot2_apply(psi, float(f[0]), float(f[1]))
        return view_offset_q0(h, u_f, tr.view_offset_fraction, tr.view_offset_max_m, math.radians(tr.view_offset_free_deg))

    def _approach_speed(self, v_s: np.ndarray) -> float:
        """v_m, raised for a fast target up to what the airframe sustains along its track in the wind."""
        r = self.cfg.rendezvous
        if not r.adapt_speed:
            return r.v_m_mps
        v2 = np.asarray(v_s, dtype=float)[:2]
        speed = float(np.hypot(*v2))
        cap = approach_cap_mps(self.envelope.max_airspeed_mps, r.max_airspeed_fraction, v2, self._wind_e(), speed)
        return adapted_v_m(r.v_m_mps, speed, r.speed_margin_mps, cap)

    def _pad_recent(self, t_s: float) -> bool:
        return (self.rel.initialised and self._last_seen_s is not None
                and t_s - self._last_seen_s <= self.cfg.tracking.loss_timeout_s)

    def _touched_down(self, t_s: float, h: float, dh: float) -> str:
        """The touchdown evidence in FINAL ('' = none yet).

        ``touchdown_confirm: predicted`` (the thesis, and lander_tuned_legacy), as before: the predicted
        height at touchdown_height_m, one fresh rangefinder reading below touchdown_height_m + 0.05 m, or
        commanded down below 0.5 m with the inertial climb rate above -0.05 m/s for touchdown_stall_s.

        ``contact``: the prediction alone never cuts the motors (a vehicle that drifted past the deck's edge
        would fall the rest of the way, issue 12); two independent sources must agree:

        - the rangefinder: three fresh readings in a row below touchdown_height_m + 0.05 m (a sensor that
          reads the landed CG's height itself) while the prediction is within 5 cm of touchdown_height_m
          (one reading can be a false short echo, 2.25); or, at the sensor's minimum (if that minimum is
          at most ``rangefinder_contact_max_m``), the same with the vehicle stopped for
          ``_RANGE_STALL_S`` (0.1 s) instead of ``touchdown_stall_s``: a 0.2 m sonar never reads the
          0.12 m of a landed Pelican's CG, and its minimum alone left a light airframe's feet up to
          10 cm above the deck, where cutting the motors dropped it at ~1.1 m/s;
        - a stall: commanded down (FINAL; it starts only with the height command down at the vehicle,
          so never while still climbing back from a go-around) yet the vehicle not moving
          vertically (two-sided, climbing is not a stall: the autopilot's climb rate |v_z| < 0.05 m/s,
          or the height above the pad not changing, |dh| < 0.05 m/s) for ``touchdown_stall_s``, below
          0.5 m.  Both: the inertial rate sees the stop at once (the height filter's velocity only once
          the sonar or baro correct it), the relative one is right on a heaving deck.  Open: over a
          deck that rises at ~the final descent rate the inertial rate is ~0 while still closing.
        """
        tr = self.cfg.tracking
        rng = self._range
        fresh_rng = rng is not None and rng.distance_m is not None and t_s - rng.t_s < 0.3
        at_min = False  # 'contact': the rangefinder at its minimum (close, not proof of contact)
        if tr.touchdown_confirm == "predicted":
            if fresh_rng and float(rng.distance_m) < tr.touchdown_height_m + 0.05:
                return f"rangefinder {float(rng.distance_m):.2f} m, predicted height {h:.2f} m"
            if h <= tr.touchdown_height_m:
                return f"predicted height {h:.2f} m"
            _, v_q = self._veh.at(t_s)
            stalled = h < 0.5 and v_q[2] > -0.05 and self._dh_cmd < 0.0
        else:
            # the autopilot's land detector (thrust low, not moving, for its own confirmation time: PX4
            # land_detector, ArduPilot land_complete), if it went to ON_GROUND during this FINAL and is fresh
            ap, since = self._ap_landed_state, self._ap_on_ground_since
            if (ap is not None and since is not None and t_s - ap.t_s < 1.0 and h < 0.5 and self._dh_cmd < 0.0
                    and since >= t_s - self._sm.time_in_phase(t_s)):
                return f"autopilot reports landed (EXTENDED_SYS_STATE ON_GROUND), predicted height {h:.2f} m"
            if fresh_rng and self._range_low_n >= 3 and h <= tr.touchdown_height_m + 0.05:
                d = float(rng.distance_m)
                if d < tr.touchdown_height_m + 0.05 and d > rng.min_m + 0.02:
                    return f"rangefinder {d:.2f} m, predicted height {h:.2f} m"  # it reads the landed CG itself
                at_min = self._at_contact_range(t_s)
            # two independent sensors agree (the height estimate may be off by metres: the sonar says where
            # the surface is), so no "below 0.5 m" as for the stall
            dv = self._impact_dv(t_s) if self._dh_cmd < 0.0 and self._at_contact_range(t_s) else None
            if dv is not None:
                assert rng is not None  # _at_contact_range
                return (f"impact: {dv:.2f} m/s stopped in {self._impact.window_s:.1f} s that the thrust did not "
                        f"stop, rangefinder at its minimum {rng.min_m:.2f} m, predicted height {h:.2f} m")
            _, v_q = self._veh.at(t_s)
            stalled = h < 0.5 and self._dh_cmd < 0.0 and (abs(float(v_q[2])) < 0.05 or abs(dh) < 0.05)
        if stalled:
            if self._touch_s is None:
                self._touch_s = t_s
            # A sonar at its minimum says "within min_m of a surface", not "on it": the feet can still
            # be 10 cm up (a light airframe's CG sits lower than the sonar's minimum), and cutting the
            # motors there dropped it at ~1.1 m/s.  So it only shortens the stall that proves contact.
            need_s = min(tr.touchdown_stall_s, _RANGE_STALL_S) if at_min else tr.touchdown_stall_s
            if t_s - self._touch_s > need_s:
                if at_min:
                    return (f"rangefinder at its minimum {rng.min_m:.2f} m and stopped descending for "
                            f"{need_s:.2f} s, predicted height {h:.2f} m")
                return f"stopped descending for {tr.touchdown_stall_s:.1f} s, predicted height {h:.2f} m"
            return ""
        self._touch_s = None
        return ""

    def _stale_reason(self, t_s: float) -> str:
        st = self.cfg.start
        if t_s - self._last_att.t_s > st.stale_attitude_s:
            return f"attitude stale ({t_s - self._last_att.t_s:.2f} s)"
        if self._veh.t_s is None or t_s - self._veh.t_s > st.stale_nav_s:
            return "vehicle position stale"
        if self._sm.phase in (P.RENDEZVOUS, P.ACQUISITION) and (self._tgt.t_s is None or t_s - self._tgt.t_s > st.stale_target_s):
            return "target GPS stale"
        return ""

    def _dt(self, t_s: float) -> float:
        if self._t_last_step is None or t_s <= self._t_last_step:
            dt = 0.02 if self._t_last_step is None else 0.0
        else:
            dt = min(t_s - self._t_last_step, 0.5)  # a long gap must not explode the integrators
        self._t_last_step = max(t_s, self._t_last_step or t_s)
        return dt

    def _hold_height_e(self, t_s, dt, psi, u_q0, p_q, v_q, reason) -> Setpoint:
        """Inertial-stage height hold on the vehicle's nav altitude (3.26)."""
        a_z = self._hctl.update(dt, self._z_cmd_e, p_q[2], 0.0, v_q[2])
        climb = self._hctl.climb_rate(self._z_cmd_e, p_q[2], 0.0)
        self._status.update({"alt_m": float(p_q[2]), "alt_cmd_m": float(self._z_cmd_e)})
        return self._setpoint(t_s, u_q0[0], u_q0[1], a_z, psi, reason, climb_rate=climb)

    def _setpoint(self, t_s, u_x, u_y, a_z, psi, reason, climb_rate: float = 0.0,
                  thrust_override: float | None = None) -> Setpoint:
        v = self.cfg.vehicle
        ux, uy = _clip_norm(u_x, u_y, v.max_accel_mps2)
        inv = invert(ux, uy, a_z, math.radians(v.max_tilt_deg))  # (3.1)-(3.2) + (3.26)
        if thrust_override is not None:
            thrust = thrust_override
            roll = pitch = 0.0
        else:
            thrust = min(v.thrust_max, max(v.thrust_min, self._hover.normalized(inv.specific_thrust_mps2)))
            roll, pitch = inv.roll_rad, inv.pitch_rad
        self._last_cmd_thrust = thrust
        R_t = rotation_from_euler_zyx(self._yaw_hold, pitch, roll)
        return Setpoint(
            t_s=t_s, roll_rad=roll, pitch_rad=pitch, yaw_rate_radps=0.0, thrust_norm=float(thrust), phase=self._sm.phase,
            reason=reason, R_e_q_target=R_t, climb_rate_mps=float(climb_rate) if thrust_override is None else -self.cfg.height.max_descent_rate_mps,
            active=True, debug={"u_x": float(ux), "u_y": float(uy), "a_z": float(a_z), "tilt_limited": float(inv.tilt_limited)},
        )

    def _passive(self, t_s: float, reason: str) -> Setpoint:
        self._last_cmd_thrust = None
        return Setpoint(t_s=t_s, roll_rad=0.0, pitch_rad=0.0, yaw_rate_radps=0.0, thrust_norm=0.0,
                        phase=self._sm.phase, reason=reason, R_e_q_target=None, active=False)


def _tilt(R_e_q: np.ndarray) -> np.ndarray:
    """R_Q^Q0 = R_z(-psi) R_E^Q as a matrix: the attitude without its heading (roll and pitch)."""
    M = np.asarray(R_e_q, dtype=float)
    psi = math.atan2(M[1, 0], M[0, 0])
    c, sn = math.cos(psi), math.sin(psi)
    return np.array([[c, sn, 0.0], [-sn, c, 0.0], [0.0, 0.0, 1.0]]) @ M


def _finite_time(t: float) -> bool:
    return isinstance(t, (int, float)) and math.isfinite(t)


def _clip_norm(x: float, y: float, lim: float) -> tuple[float, float]:
    n = math.hypot(x, y)
    if not math.isfinite(n):
        return 0.0, 0.0
    if n > lim:
        return x * lim / n, y * lim / n
    return x, y


__all__ = ["Lander", "G_MPS2"]
