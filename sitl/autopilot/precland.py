"""The autopilots' own precision landing, fed by LANDING_TARGET, as their firmware does it.

Sans IO, driven by :class:`sitl.autopilot.core.Autopilot` (which only calls in here when a
LANDING_TARGET has arrived or a precision-landing mode is flown, so the rest of the simulated
autopilot is unchanged without one).  Read from the firmware (docs/sitl-autopilot.md cites
the files and the commits read):

PX4 (``AUTO.PRECLAND``, or MAV_CMD_NAV_LAND with param2 = 1 opportunistic / 2 required):
- mavlink_receiver ``handle_message_landing_target``: ``position_valid`` + MAV_FRAME_LOCAL_NED
  -> ``landing_target_pose`` (x/y/z_abs) stamped ``sync_stamp(time_usec)``; no
  ``position_valid`` -> ``irlock_report`` (pos_x/y = angle_x/y) stamped at arrival; other frames
  refused.
- :class:`Px4Lte` = landing_target_estimator (LandingTargetEstimator.cpp): ray
  ``R_att S (scale_x pos_x, scale_y pos_y, 1)``, scaled by the rangefinder's dist_bottom; one
  2-state KF per axis predicted with -vehicle acceleration (LTEST_ACC_UNC), measurement variance
  LTEST_MEAS_UNC * dist^2, chi-square gate; published on the second measurement; 2 s timeout.
  LTEST_MODE (moving / stationary) only flags ``is_static`` for EKF2's velocity aiding, which
  this simulator does not model: the filter is the same in both modes.
- :class:`Px4PrecLand` = navigator/precland.cpp: Start -> HorizontalApproach (position setpoint
  on the target, slew-rate limited by MPC_XY_CRUISE / MPC_ACC_HOR, at the altitude it was
  entered) -> within PLD_HACC_RAD (x and y) for 2 s -> DescendAboveTarget (land setpoint on the
  target) -> target lost below PLD_FAPPR_ALT -> FinalApproach (land where it is); target not
  seen: Search (climb to PLD_SRCH_ALT above home, PLD_SRCH_TOUT) at most PLD_MAX_SRCH times,
  then Fallback (normal land here); 10 s in HorizontalApproach without getting close -> Fallback
  (STATE_TIMEOUT).  Position setpoints carry no velocity: a moving pad is chased with the
  position loop's lag.

ArduPilot (LAND with PLND_ENABLED = 1, PLND_TYPE = 1):
- :class:`ApPrecLand` = AC_PrecLand + AC_PrecLand_Companion + AC_PrecLand_StateMachine:
  line of sight from ``(x, y, z) / distance`` (BODY_FRD, ``position_valid``) or
  ``(-tan(angle_y), tan(angle_x), 1)``; rotated by the attitude PLND_LAG old (inertial history),
  scaled by ``distance`` or the rangefinder; PLND_EST_TYPE 0 (raw: position = measurement,
  velocity = -vehicle velocity) or 1 (PosVelEKF per axis, PLND_ACC_P_NSE, NIS < 3 gate with
  3 outliers forcing a fusion, 2 s of measurements before "acquired"); output predicted from
  the delayed horizon to now with the vehicle's delta velocities.  Lost after 2 s without a
  fused measurement.  Target velocity is handed to the position controller only with
  PLND_OPTIONS bit 0 (moving target) and the KF.  Retry state machine (PLND_STRICT,
  PLND_RET_MAX, PLND_TIMEOUT, PLND_RET_BEHAVE, PLND_ALT_MIN / PLND_ALT_MAX on the rangefinder).
- Copter ``Mode::land_run_horizontal_control`` / ``land_run_vertical_control``: position +
  velocity target on the pad while acquired; no descent while farther than PLND_XY_DIST_MAX;
  slowed descent between 0.35 and 2 m (rangefinder); LAND_SPEED below LAND_ALT_LOW,
  WPNAV_SPEED_DN above.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np

from companion.frames import ned_to_enu
from companion.mavlink_codec import MAVLinkMessage, mavlink

from .nav import _rot_body_to_e

MAV_FRAME_LOCAL_NED = int(mavlink.MAV_FRAME_LOCAL_NED)
MAV_FRAME_BODY_FRD = int(mavlink.MAV_FRAME_BODY_FRD)


@dataclass(frozen=True)
class LandingTarget:
    """LANDING_TARGET as the autopilot decodes it (the sitl's own copy: sitl does not use the
    companion's encoder; any object with these attributes is accepted, e.g. the harness's)."""

    time_usec: int
    frame: int
    angle_x_rad: float
    angle_y_rad: float
    distance_m: float
    x_m: float = 0.0
    y_m: float = 0.0
    z_m: float = 0.0
    position_valid: bool = False

    @property
    def xyz_m(self) -> np.ndarray:
        return np.array([self.x_m, self.y_m, self.z_m])


def decode_landing_target(msg: MAVLinkMessage) -> LandingTarget | None:
    """pymavlink LANDING_TARGET -> LandingTarget; None with non-finite fields (dropped, counted)."""
    vals = [float(msg.angle_x), float(msg.angle_y), float(msg.distance)]
    pv = bool(getattr(msg, "position_valid", 0))
    xyz = [float(getattr(msg, k, 0.0)) for k in ("x", "y", "z")]
    if not all(math.isfinite(v) for v in vals) or (pv and not all(math.isfinite(v) for v in xyz)):
        return None
    return LandingTarget(int(msg.time_usec), int(msg.frame), vals[0], vals[1], vals[2], xyz[0], xyz[1], xyz[2], pv)


def px4_sensor_rotation(sens_rot: int) -> np.ndarray:
    """LTEST_SENS_ROT (0..7: yaw k * 45 deg) as the matrix sensor -> body."""
    a = math.radians(45.0 * int(sens_rot))
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

LTE_TIMEOUT_S = 2.0          # landing_target_estimator_TIMEOUT_US
CHI2_GATE_5PCT = 3.84        # PX4 KalmanFilter::update outlier gate (beta > 3.84 rejects)
PLD_STATE_TIMEOUT_S = 10.0   # precland.cpp STATE_TIMEOUT
PLD_REACHED_HOLD_S = 2.0     # precland.cpp: 2 s at the start point / above the target
PLD_NAV_PERIOD_S = 0.05      # navigator loop (precland's slewrate assumes 50 ms)
AP_TARGET_TIMEOUT_S = 2.0    # AC_PrecLand LANDING_TARGET_TIMEOUT_MS
AP_EKF_INIT_S = 2.0          # EKF_INIT_TIME_MS
AP_EKF_INIT_GAP_S = 0.5      # EKF_INIT_SENSOR_MIN_UPDATE_MS
AP_LOS_TIMEOUT_S = 1.0       # AC_PrecLand_Companion::update: a measurement older than 1 s is gone
AP_LOST_TIMEOUT_S = 180.0    # LANDING_TARGET_LOST_TIMEOUT_MS
AP_LOST_DIST_M = 30.0        # LANDING_TARGET_LOST_DIST_THRESH_M
AP_RETRY_POS_ERR_M = 0.75    # AC_PrecLand_StateMachine MAX_POS_ERROR_M
AP_RETRY_OFFSET_ALT_M = 1.5  # RETRY_OFFSET_ALT_M
AP_FAILSAFE_HOLD_S = 7.0     # FAILSAFE_INIT_TIMEOUT_MS


@dataclass
class Kf2:
    """One axis, state [relative position, relative velocity] (PX4 KalmanFilter / ArduPilot PosVelEKF)."""

    x: float = 0.0
    v: float = 0.0
    p00: float = 1.0
    p01: float = 0.0
    p11: float = 1.0

    def init(self, x: float, var_x: float, v: float, var_v: float) -> None:
        self.x, self.v, self.p00, self.p01, self.p11 = x, v, var_x, 0.0, var_v

    def predict_acc(self, dt: float, acc: float, acc_var: float) -> None:
        """x += v dt + a dt^2/2, v += a dt; Q = G acc_var G^T, G = [dt^2/2, dt] (PX4)."""
        self.x += self.v * dt + 0.5 * acc * dt * dt
        self.v += acc * dt
        g0, g1 = 0.5 * dt * dt, dt
        p00 = self.p00 + dt * (2.0 * self.p01 + dt * self.p11) + g0 * g0 * acc_var
        p01 = self.p01 + dt * self.p11 + g0 * g1 * acc_var
        self.p00, self.p01, self.p11 = p00, p01, self.p11 + g1 * g1 * acc_var

    def predict_dvel(self, dt: float, dvel: float, dvel_noise: float) -> None:
        """ArduPilot PosVelEKF::predict: x += v dt, v += dvel; velocity variance += noise^2."""
        self.x += self.v * dt
        self.v += dvel
        p00 = self.p00 + dt * (2.0 * self.p01 + dt * self.p11)
        self.p00, self.p01, self.p11 = p00, self.p01 + dt * self.p11, self.p11 + dvel_noise * dvel_noise

    def nis(self, z: float, r: float) -> float:
        y = z - self.x
        return y * y / (self.p00 + r)

    def fuse(self, z: float, r: float) -> None:
        s = self.p00 + r
        k0, k1 = self.p00 / s, self.p01 / s
        y = z - self.x
        self.x += k0 * y
        self.v += k1 * y
        p00, p01, p11 = self.p00, self.p01, self.p11
        self.p00, self.p01, self.p11 = (1 - k0) * p00, (1 - k0) * p01, p11 - k1 * p01


@dataclass(frozen=True)
class TargetPose:
    """PX4 landing_target_pose: target in the local frame (ENU here), when it was published."""

    t_s: float
    p_e_m: np.ndarray  # x_abs, y_abs, z_abs (ENU)
    rel_valid: bool


class Px4Lte:
    """landing_target_estimator on irlock_report (angles); LOCAL_NED reports bypass it (see module doc)."""

    def __init__(self) -> None:
        self.kx, self.ky = Kf2(), Kf2()
        self.initialised = False
        self.t_last_update: float | None = None
        self.t_last_predict: float | None = None
        self.rejected = 0
        self.pose: TargetPose | None = None
        self.published = 0

    def predict(self, t: float, a_e: tuple[float, float, float], p: Any) -> None:
        if not self.initialised:
            return
        if self.t_last_update is not None and t - self.t_last_update > LTE_TIMEOUT_S:
            self.initialised = False  # PX4_WARN("Timeout")
            return
        dt = t - (self.t_last_predict or t)
        self.t_last_predict = t
        if dt > 0.0:
            # NED x = north = ENU y; the filter runs in NED as PX4's does
            self.kx.predict_acc(dt, -a_e[1], p.ltest_acc_unc)
            self.ky.predict_acc(dt, -a_e[0], p.ltest_acc_unc)

    def on_irlock(self, t: float, pos_x: float, pos_y: float, q_e_q: tuple, p_e: list, v_e: list,
                  dist_bottom_m: float | None, p: Any) -> None:
        if dist_bottom_m is None or not (math.isfinite(pos_x) and math.isfinite(pos_y)):
            return  # no dist_bottom: LTE cannot scale the ray
        s = px4_sensor_rotation(p.ltest_sens_rot) @ np.array([pos_x * p.ltest_scale_x, pos_y * p.ltest_scale_y, 1.0])
        # body FRD -> FLU -> ENU (the estimate's attitude, as PX4's vehicle_attitude) -> NED
        r_e = _rot_body_to_e(q_e_q, (float(s[0]), -float(s[1]), -float(s[2])))
        rn, re, rd = r_e[1], r_e[0], -r_e[2]
        if abs(rd) < 1e-6:
            return
        dist = dist_bottom_m  # LTEST_SENS_POS_Z = 0
        mx, my = rn / rd * dist, re / rd * dist
        if not self.initialised:
            self.kx.init(mx, p.ltest_pos_unc_in, -v_e[1], p.ltest_vel_unc_in)
            self.ky.init(my, p.ltest_pos_unc_in, -v_e[0], p.ltest_vel_unc_in)
            self.initialised = True
            self.t_last_update = self.t_last_predict = t
            return
        r = p.ltest_meas_unc * dist * dist
        ok_x = self.kx.nis(mx, r) <= CHI2_GATE_5PCT
        ok_y = self.ky.nis(my, r) <= CHI2_GATE_5PCT
        if ok_x:
            self.kx.fuse(mx, r)
        if ok_y:
            self.ky.fuse(my, r)
        if not (ok_x and ok_y):
            self.rejected += 1
            return
        # x_abs = x_rel + local position (NED) -> ENU
        self.pose = TargetPose(t, np.array([p_e[0] + self.ky.x, p_e[1] + self.kx.x, p_e[2] - dist]), True)
        self.published += 1
        self.t_last_update = self.t_last_predict = t


class Px4PrecLand:
    """navigator/precland.cpp (see module doc), run every PLD_NAV_PERIOD_S."""

    START, HORIZONTAL_APPROACH, DESCEND_ABOVE_TARGET, FINAL_APPROACH, SEARCH, FALLBACK, DONE = (
        "Start", "HorizontalApproach", "DescendAboveTarget", "FinalApproach", "Search", "Fallback", "Done")

    def __init__(self, required: bool = True) -> None:
        self.required = required
        self.state = self.START
        self.search_cnt = 0
        self.t_state = 0.0
        self.t_point_reached: float | None = None
        self.t_target_acquired: float | None = None
        self.sp_xy = (0.0, 0.0)
        self.sp_alt = 0.0
        self.sp_land = False
        self.approach_alt = 0.0
        self.last_pose_t: float | None = None
        self._slew_t: float | None = None
        self._sp_prev = np.zeros(2)
        self._sp_prev2 = np.zeros(2)
        self.transitions: list[tuple[float, str]] = []
        self.started = False

    def _to(self, t: float, state: str) -> None:
        self.state = state
        self.t_state = t
        self.transitions.append((t, state))

    def activate(self, t: float, pos: list) -> None:
        self.sp_xy = (pos[0], pos[1])
        self.sp_alt = pos[2]
        self.search_cnt = 0
        self._slew_t = None
        self.started = True
        self._switch_start(t)

    # ---- conditions (check_state_conditions)
    def _cond(self, state: str, t: float, pose: TargetPose | None, valid: bool, updated: bool, pos: list, p: Any) -> bool:
        if state == self.START:
            return self.search_cnt <= p.pld_max_srch
        if state == self.HORIZONTAL_APPROACH:
            if self.state == self.HORIZONTAL_APPROACH and pose is not None:
                if abs(pose.p_e_m[0] - pos[0]) < p.pld_hacc_rad and abs(pose.p_e_m[1] - pos[1]) < p.pld_hacc_rad:
                    return valid
                return True
            return updated and valid
        if state == self.DESCEND_ABOVE_TARGET:
            if self.state == self.DESCEND_ABOVE_TARGET:
                if self._cond(self.FINAL_APPROACH, t, pose, valid, updated, pos, p):
                    return pose is not None and t - pose.t_s < 0.5
                return valid
            return (updated and pose is not None and abs(pose.p_e_m[0] - pos[0]) < p.pld_hacc_rad
                    and abs(pose.p_e_m[1] - pos[1]) < p.pld_hacc_rad)
        if state == self.FINAL_APPROACH:
            # (z_abs - z) in NED = height above the target
            return valid and pose is not None and (pos[2] - pose.p_e_m[2]) < p.pld_fappr_alt
        return True

    def _switch_start(self, t: float) -> bool:
        self.sp_land = False
        self.search_cnt += 1
        self.t_point_reached = None
        self._to(t, self.START)
        return True

    def step(self, t: float, pose: TargetPose | None, pos: list, vel: list, home_z: float, landed: bool, p: Any) -> None:
        updated = pose is not None and pose.t_s != self.last_pose_t
        if updated:
            self.last_pose_t = pose.t_s
        valid = pose is not None and (t - pose.t_s) <= p.pld_btout
        if landed:
            if self.state != self.DONE:
                self._to(t, self.DONE)
            return
        c = lambda s: self._cond(s, t, pose, valid, updated, pos, p)  # noqa: E731
        st = self.state
        if st == self.START:
            if c(self.HORIZONTAL_APPROACH):
                self._enter_ha(t, pos)
                return
            if not self.required:
                self._fallback(t, pos)
                return
            if math.hypot(self.sp_xy[0] - pos[0], self.sp_xy[1] - pos[1]) < p.nav_acc_rad:
                if self.t_point_reached is None:
                    self.t_point_reached = t
                if p.pld_srch_tout > 0:
                    if t - self.t_point_reached > PLD_REACHED_HOLD_S:
                        self.sp_alt = home_z + p.pld_srch_alt
                        self.sp_land = False
                        self.t_target_acquired = None
                        self._to(t, self.SEARCH)
                else:
                    self._fallback(t, pos)
        elif st == self.HORIZONTAL_APPROACH:
            if not c(self.HORIZONTAL_APPROACH):
                self.sp_xy, self.sp_alt = (pos[0], pos[1]), pos[2]
                if not (c(self.START) and self._switch_start(t)):
                    self._fallback(t, pos)
                return
            if c(self.DESCEND_ABOVE_TARGET):
                if self.t_point_reached is None:
                    self.t_point_reached = t
                if t - self.t_point_reached > PLD_REACHED_HOLD_S and c(self.DESCEND_ABOVE_TARGET):
                    self._to(t, self.DESCEND_ABOVE_TARGET)
                    return
            if t - self.t_state > PLD_STATE_TIMEOUT_S:
                self._fallback(t, pos)  # "Precision landing took too long during horizontal approach phase."
                return
            assert pose is not None
            self.sp_xy = self._slewrate(t, float(pose.p_e_m[0]), float(pose.p_e_m[1]), vel, p)
            self.sp_alt = self.approach_alt
            self.sp_land = False
        elif st == self.DESCEND_ABOVE_TARGET:
            if not c(self.DESCEND_ABOVE_TARGET):
                if c(self.FINAL_APPROACH):
                    self._to(t, self.FINAL_APPROACH)
                    return
                self.sp_xy, self.sp_alt = (pos[0], pos[1]), pos[2]
                if not (c(self.START) and self._switch_start(t)):
                    self._fallback(t, pos)
                return
            assert pose is not None
            self.sp_xy = (float(pose.p_e_m[0]), float(pose.p_e_m[1]))
            self.sp_land = True
        elif st == self.SEARCH:
            if c(self.HORIZONTAL_APPROACH) and self.t_target_acquired is None:
                self.t_target_acquired = t
                self.sp_alt = min(pos[2] + 1.0, self.sp_alt)
            if self.t_target_acquired is not None and t - self.t_target_acquired > 1.0 and c(self.HORIZONTAL_APPROACH):
                self._enter_ha(t, pos)
                return
            if t - self.t_state > p.pld_srch_tout:
                self._fallback(t, pos)  # "Search timed out"

    def _enter_ha(self, t: float, pos: list) -> None:
        self.approach_alt = pos[2]
        self.t_point_reached = None
        self._to(t, self.HORIZONTAL_APPROACH)

    def _fallback(self, t: float, pos: list) -> None:
        self.sp_xy, self.sp_alt = (pos[0], pos[1]), pos[2]
        self.sp_land = True
        self._to(t, self.FALLBACK)

    def _slewrate(self, t: float, x: float, y: float, vel: list, p: Any) -> tuple[float, float]:
        """precland.cpp ``slewrate``: cruise speed, acceleration and stopping-distance limits."""
        cur = np.array([x, y])
        if self._slew_t is None:
            dt = 0.05
            self._sp_prev = np.array(self.sp_xy, dtype=float)
            self._sp_prev2 = self._sp_prev - np.array([vel[0], vel[1]]) * dt
        else:
            dt = t - self._slew_t
            if dt <= 1e-6:
                return self.sp_xy
        self._slew_t = t
        v = (cur - self._sp_prev) / dt
        n = float(np.linalg.norm(v))
        if n > p.mpc_xy_cruise:
            cur = self._sp_prev + v / n * p.mpc_xy_cruise * dt
        a = (cur - 2.0 * self._sp_prev + self._sp_prev2) / (dt * dt)
        n = float(np.linalg.norm(a))
        if n > p.mpc_acc_hor:
            cur = 2.0 * self._sp_prev - self._sp_prev2 + a / n * p.mpc_acc_hor * dt * dt
        max_spd = math.sqrt(p.mpc_acc_hor * float(np.linalg.norm(self._sp_prev - np.array([x, y]))))
        v = (cur - self._sp_prev) / dt
        n = float(np.linalg.norm(v))
        if n > max_spd:
            cur = self._sp_prev + (v / n * max_spd * dt if n > 0 else 0.0)
        self._sp_prev2, self._sp_prev = self._sp_prev, cur
        return float(cur[0]), float(cur[1])


@dataclass
class _Inertial:
    t: float
    q: tuple
    v_e: tuple
    dv_e: tuple
    dt: float
    p_e: tuple


class ApPrecLand:
    """AC_PrecLand (+ Companion backend, + StateMachine) and Copter's LAND use of it."""

    FOUND, RECENTLY_LOST, NEVER_SEEN, OUT_OF_RANGE = "found", "recently_lost", "never_seen", "out_of_range"

    def __init__(self, p: Any, rate_hz: float) -> None:
        n = max(1, int(round(p.plnd_lag * rate_hz)))
        self.hist: deque[_Inertial] = deque(maxlen=n)
        self.kx, self.ky = Kf2(), Kf2()
        self.est_initialised = False
        self.acquired = False
        self.t_est_init = 0.0
        self.t_last_update = -1e9
        self.los: np.ndarray | None = None
        self.distance = 0.0
        self.t_los: float | None = None
        self.t_los_used: float | None = None
        self.outliers = 0
        self.rel_est = np.zeros(2)    # ENU x, y
        self.vrel_est = np.zeros(2)
        self.rel_out = np.zeros(2)
        self.vrel_out = np.zeros(2)
        self.meas_rel = np.zeros(3)   # ENU
        self.target_state = self.NEVER_SEEN
        self.t_last_valid_target = -1e9
        self.last_vehicle_pos: np.ndarray | None = None
        self.last_target_pos: np.ndarray | None = None
        self.wrong_frame = 0
        self._v_prev: tuple | None = None
        # state machine
        self.retry_count = 0
        self.lost_action = "init"
        self.retry_state = "init"
        self.failsafe_since: float | None = None
        self.status = "descend"
        self.retry_pos: np.ndarray | None = None

    # ---- backend (AC_PrecLand_Companion::handle_msg)
    def on_landing_target(self, t: float, lt: Any) -> None:
        if lt.position_valid:
            if lt.frame != MAV_FRAME_BODY_FRD:
                self.wrong_frame += 1  # "Plnd: Frame not supported"
                return
            if not lt.distance_m > 0:
                return
            los = lt.xyz_m / lt.distance_m
        else:
            los = np.array([-math.tan(lt.angle_y_rad), math.tan(lt.angle_x_rad), 1.0])
            los /= float(np.linalg.norm(los))
        self.distance = float(lt.distance_m)
        self.los, self.t_los = los, t

    def reset_state_machine(self) -> None:
        """AC_PrecLand_StateMachine::init: on every mode change."""
        self.retry_count = 0
        self._reset_failed()

    def _reset_failed(self) -> None:
        self.lost_action = "init"
        self.retry_state = "init"
        self.failsafe_since = None

    # ---- AC_PrecLand::update (every control tick)
    def update(self, t: float, dt: float, q: tuple, p_e: list, v_e: list, range_m: float | None, p: Any) -> None:
        dv = (0.0, 0.0, 0.0) if self._v_prev is None else tuple(v_e[i] - self._v_prev[i] for i in range(3))
        self._v_prev = (v_e[0], v_e[1], v_e[2])
        self.hist.append(_Inertial(t, q, (v_e[0], v_e[1], v_e[2]), dv, dt, (p_e[0], p_e[1], p_e[2])))
        if self.t_los is not None and t - self.t_los > AP_LOS_TIMEOUT_S:
            self.los = None
        self._run_estimator(t, range_m, p)
        self._check_target_status(t, p_e, range_m, p)

    def target_acquired(self, t: float) -> bool:
        if t - self.t_last_update > AP_TARGET_TIMEOUT_S:
            self.est_initialised = False
            self.acquired = False
        return self.acquired

    def _construct_meas(self, range_m: float | None, p: Any) -> bool:
        if self.los is None or self.t_los == self.t_los_used:
            return False
        self.t_los_used = self.t_los
        d = self.hist[0]
        los = self.los
        if not los[2] > 0.0:  # not along the approach vector (PLND_ORIENT = down)
            return False
        alt_ok = (range_m is not None and range_m > 0.0) or self.distance > 0.0
        if not alt_ok:
            return False
        los_e = np.array(_rot_body_to_e(d.q, (float(los[0]), -float(los[1]), -float(los[2]))))  # FRD -> FLU -> E
        down_e = np.array(_rot_body_to_e(d.q, (0.0, 0.0, -1.0)))
        if self.distance > 0.0:
            dist = self.distance
        else:
            dist = max(float(range_m), 0.0) / max(float(np.dot(los_e, down_e)), 1e-6)  # PLND_CAM_POS = 0
        self.meas_rel = los_e * dist
        self.last_vehicle_pos = np.array(d.p_e)
        return True

    def _run_estimator(self, t: float, range_m: float | None, p: Any) -> None:
        d = self.hist[0]
        if p.plnd_est_type == 0:
            if self.target_acquired(t):
                self.rel_est -= np.array(d.v_e[:2]) * d.dt
                self.vrel_est = -np.array(d.v_e[:2])
            if self._construct_meas(range_m, p):
                self.est_initialised = True
                self.rel_est = self.meas_rel[:2].copy()
                self.vrel_est = -np.array(d.v_e[:2])
                self.t_last_update = t
                self.acquired = True
            if self.target_acquired(t):
                self._output()
            return
        if self.target_acquired(t) or self.est_initialised:
            self.kx.predict_dvel(d.dt, -d.dv_e[0], p.plnd_acc_p_nse * d.dt)
            self.ky.predict_dvel(d.dt, -d.dv_e[1], p.plnd_acc_p_nse * d.dt)
        if self._construct_meas(range_m, p):
            h = -float(self.meas_rel[2])  # height above the target (NED z of the measurement)
            var = (h * 0.01 + 0.02) ** 2  # gyro term ~0 in a steady descent
            if not self.est_initialised:
                self.kx.init(float(self.meas_rel[0]), var, -d.v_e[0], 4.0)
                self.ky.init(float(self.meas_rel[1]), var, -d.v_e[1], 4.0)
                self.t_last_update = self.t_est_init = t
                self.est_initialised = True
            else:
                nis = max(self.kx.nis(float(self.meas_rel[0]), var), self.ky.nis(float(self.meas_rel[1]), var))
                if nis < 3.0 or self.outliers >= 3:
                    self.outliers = 0
                    self.kx.fuse(float(self.meas_rel[0]), var)
                    self.ky.fuse(float(self.meas_rel[1]), var)
                    self.t_last_update = t
                else:
                    self.outliers += 1
        # check_ekf_init_timeout
        if not self.target_acquired(t) and self.est_initialised:
            if t - self.t_last_update > AP_EKF_INIT_GAP_S:
                self.est_initialised = False  # "PrecLand: Init Failed"
            elif t - self.t_est_init > AP_EKF_INIT_S:
                self.acquired = True  # "PrecLand: Init Complete"
        if self.target_acquired(t):
            self.rel_est = np.array([self.kx.x, self.ky.x])
            self.vrel_est = np.array([self.kx.v, self.ky.v])
            self._output()

    def _output(self) -> None:
        pos, vel = self.rel_est.copy(), self.vrel_est.copy()
        for f in list(self.hist)[1:]:
            vel -= np.array(f.dv_e[:2])
            pos += vel * f.dt
        self.rel_out, self.vrel_out = pos, vel

    def _check_target_status(self, t: float, p_e: list, range_m: float | None, p: Any) -> None:
        if self.target_acquired(t):
            self.target_state = self.FOUND
            self.t_last_valid_target = t
            self.last_target_pos = np.array([p_e[0] + self.rel_out[0], p_e[1] + self.rel_out[1], p_e[2]])
            return
        self.target_state = self.RECENTLY_LOST if self.target_state in (self.FOUND, self.RECENTLY_LOST) else self.NEVER_SEEN
        in_range = True
        if p.plnd_alt_max != 0.0 or p.plnd_alt_min != 0.0:
            if range_m is None or (p.plnd_alt_max != 0.0 and range_m > p.plnd_alt_max) or \
                    (p.plnd_alt_min != 0.0 and range_m < p.plnd_alt_min):
                in_range = False
        if not in_range:
            self.target_state = self.OUT_OF_RANGE
            return
        if self.target_state == self.RECENTLY_LOST and self.last_vehicle_pos is not None:
            if t - self.t_last_valid_target > AP_LOST_TIMEOUT_S or \
                    math.hypot(p_e[0] - self.last_vehicle_pos[0], p_e[1] - self.last_vehicle_pos[1]) > AP_LOST_DIST_M:
                self.target_state = self.NEVER_SEEN

    # ---- AC_PrecLand_StateMachine::update
    def state_machine(self, t: float, p_e: list, p: Any) -> str:
        ts = self.target_state
        if ts in (self.OUT_OF_RANGE, self.FOUND):
            self._reset_failed()
            return "descend"
        if ts == self.NEVER_SEEN:
            return "failsafe"
        # recently lost
        if self.lost_action == "init":
            self.lost_action = "land_vertically" if p.plnd_strict == 0 else "descend"
            return "descend"
        if self.lost_action == "descend":
            if t - self.t_last_valid_target >= p.plnd_timeout:
                self.lost_action, self.retry_state = "retry", "init"
            return "descend"
        if self.lost_action == "land_vertically":
            return "descend"
        return self._retry(t, p_e, p)

    def _retry(self, t: float, p_e: list, p: Any) -> str:
        if p.plnd_ret_max == 0 or self.retry_count > p.plnd_ret_max:
            return "failsafe"
        src = self.last_target_pos if p.plnd_ret_behave == 1 else self.last_vehicle_pos
        if src is None:
            return "failsafe"
        go = np.array([src[0], src[1], src[2] + AP_RETRY_OFFSET_ALT_M])  # ENU: up
        if self.retry_state == "init":
            self.retry_count += 1
            self.retry_state = "in_progress"
            self.retry_pos = go
            return "retrying"
        if self.retry_state == "in_progress":
            self.retry_pos = go
            if float(np.linalg.norm(go - np.array(p_e))) < AP_RETRY_POS_ERR_M:
                self.retry_state = "descend"
            return "retrying"
        if self.retry_state == "descend":
            z = go[2] - AP_RETRY_OFFSET_ALT_M
            self.retry_pos = np.array([p_e[0], p_e[1], z])
            if abs(p_e[2] - z) < AP_RETRY_POS_ERR_M:
                self.retry_state = "complete"  # "PrecLand: Retry Completed"
            return "retrying"
        return "failsafe"

    def failsafe_action(self, t: float, p: Any) -> str:
        if self.failsafe_since is None:
            self.failsafe_since = t  # "PrecLand: Failsafe Measures"
        if p.plnd_strict == 2:
            return "hold"
        if p.plnd_strict == 1 and t - self.failsafe_since < AP_FAILSAFE_HOLD_S:
            return "hold"
        return "descend"

    def target_velocity(self, v_e: list, p: Any) -> np.ndarray:
        """get_target_velocity_cms: zero unless PLND_OPTIONS bit 0 and the KF."""
        if not (p.plnd_options & 1) or p.plnd_est_type == 0:
            return np.zeros(2)
        return self.vrel_out + np.array(v_e[:2])


class PrecLandSim:
    """What core.Autopilot holds: the LANDING_TARGET intake and both flavours' precland."""

    def __init__(self, ap: Any) -> None:
        self.ap = ap
        self.lte = Px4Lte()
        self.px4: Px4PrecLand | None = None
        self.px4_required = True
        self.direct_pose: TargetPose | None = None
        self.plnd: ApPrecLand | None = None
        self.received = 0
        self.refused = 0
        self._nav_accum = 0.0
        self._hold_xy: tuple[float, float] | None = None
        self._echoes: deque[tuple[float, float]] = deque(maxlen=3)

    # ---- intake
    def on_landing_target(self, lt: Any, t_rx_s: float, t_stamp_s: float | None) -> None:
        ap = self.ap
        self.received += 1
        if ap.flavour == "px4":
            if lt.position_valid and lt.frame == MAV_FRAME_LOCAL_NED:
                p = ned_to_enu(lt.xyz_m)
                self.direct_pose = TargetPose(t_stamp_s if t_stamp_s is not None else t_rx_s, p, False)
            elif lt.position_valid:
                self.refused += 1  # "landing target: coordinate frame N unsupported"
                ap._say(f"landing target: coordinate frame {lt.frame} unsupported", 2)
            else:
                est = ap.nav_est
                self.lte.on_irlock(t_rx_s, lt.angle_x_rad, lt.angle_y_rad, est.q, est.pos, est.vel,
                                   self._range(), ap.params.precland)
            return
        pl = self._plnd()
        if pl is not None:
            n0 = pl.wrong_frame
            pl.on_landing_target(t_rx_s, lt)
            if pl.wrong_frame > n0:
                self.refused += 1
                if pl.wrong_frame == 1:
                    ap._say("Plnd: Frame not supported", 6)

    def _plnd(self) -> ApPrecLand | None:
        p = self.ap.params.plnd
        if self.ap.flavour != "ardupilot" or not p.plnd_enabled or p.plnd_type != 1:
            return None
        if self.plnd is None:
            self.plnd = ApPrecLand(p, self.ap.params.control_rate_hz)
        return self.plnd

    def _range(self) -> float | None:
        """Height from the rangefinder: the median of its last 3 echoes, for 0.5 s after the last.

        A dropped ping does not make it unhealthy and one false short echo does not move it, as
        Copter's rangefinder glitch protection (3 samples) and PX4's terrain estimate ride
        through them; a raw echo would flip PLND's "sensor in range" check and restart its
        failsafe timer (AC_PrecLand_StateMachine) at every glitch."""
        r = self.ap.latest.get("RangeReading")
        if r is not None and r.distance_m is not None and (not self._echoes or r.t_s > self._echoes[-1][0]):
            self._echoes.append((float(r.t_s), float(r.distance_m)))
        if not self._echoes or self.ap.t_s - self._echoes[-1][0] > 0.5:
            return None
        return float(np.median([d for _, d in self._echoes]))

    def pose(self) -> TargetPose | None:
        """PX4 landing_target_pose: the newest of LTE's and the direct (LOCAL_NED) one."""
        a, b = self.lte.pose, self.direct_pose
        if a is None:
            return b
        if b is None:
            return a
        return a if a.t_s >= b.t_s else b

    # ---- every control period (core._tick)
    def tick(self, dt: float) -> None:
        ap = self.ap
        est = ap.nav_est
        if ap.flavour == "px4":
            self.lte.predict(ap.t_s, est.acc, ap.params.precland)
            return
        pl = self._plnd()
        if pl is not None:
            pl.update(ap.t_s, dt, est.q, est.pos, est.vel, self._range(), ap.params.plnd)

    def on_mode_enter(self, behaviour_is_precland: bool) -> None:
        ap = self.ap
        if ap.flavour == "px4" and behaviour_is_precland:
            self.px4 = Px4PrecLand(self.px4_required)
            self.px4.activate(ap.t_s, list(ap.nav_est.pos))
            self._nav_accum = PLD_NAV_PERIOD_S  # run the first step at once
            self.px4_required = True  # a later AUTO.PRECLAND mode switch is "required" again
        pl = self._plnd()
        if pl is not None:
            pl.reset_state_machine()
        self._hold_xy = None

    def state_name(self) -> str:
        """For the status line: PX4 precland's state, or ArduPilot PLND's target state."""
        if self.px4 is not None:
            return self.px4.state
        if self.plnd is not None:
            return f"{self.plnd.target_state}/{self.plnd.status}"
        return "-"

    def applies_to_land(self) -> bool:
        return self._plnd() is not None

    # ---- the mode's setpoints (core._control): (xy_sp, vz_sp or None, z_sp or None, v_ff_xy)
    def control(self, dt: float) -> tuple[tuple[float, float], float | None, float | None, tuple[float, float]]:
        ap = self.ap
        est = ap.nav_est
        pos, vel = est.pos, est.vel
        if ap.flavour == "px4":
            pl = self.px4
            if pl is None:
                self.on_mode_enter(True)
                pl = self.px4
            assert pl is not None
            self._nav_accum += dt
            if self._nav_accum >= PLD_NAV_PERIOD_S - 1e-9:
                self._nav_accum = 0.0
                pl.step(ap.t_s, self.pose(), list(pos), list(vel), float(ap.home_e_m[2]), ap.landed, ap.params.precland)
            if pl.sp_land:
                return pl.sp_xy, -ap.params.land.speed_mps, None, (0.0, 0.0)
            return pl.sp_xy, None, pl.sp_alt, (0.0, 0.0)
        pl = self._plnd()
        assert pl is not None
        p = ap.params.plnd
        t = ap.t_s
        status = pl.state_machine(t, list(pos), p)
        pl.status = status
        rng = self._range()
        if status == "retrying" and pl.retry_pos is not None:
            self._hold_xy = None
            return (float(pl.retry_pos[0]), float(pl.retry_pos[1])), None, float(pl.retry_pos[2]), (0.0, 0.0)
        pause = status == "failsafe" and pl.failsafe_action(t, p) == "hold"
        # land_run_horizontal_control
        acquired = pl.target_acquired(t)
        if acquired:
            tgt = (pos[0] + float(pl.rel_out[0]), pos[1] + float(pl.rel_out[1]))
            v_ff = pl.target_velocity(list(vel), p)
            xy, vff = tgt, (float(v_ff[0]), float(v_ff[1]))
            self._hold_xy = None
        else:
            if self._hold_xy is None:
                bt = ap.params.hold.brake_time_s
                self._hold_xy = (pos[0] + vel[0] * bt, pos[1] + vel[1] * bt)
            xy, vff = self._hold_xy, (0.0, 0.0)
        if pause:
            return xy, 0.0, None, vff
        # land_run_vertical_control
        h = rng if rng is not None else pos[2] - float(ap.home_e_m[2])
        land = ap.params.land.speed_mps
        vz = -ap.params.guided.speed_down_mps if h > p.land_alt_low else -land
        if acquired:
            err = math.hypot(xy[0] - pos[0], xy[1] - pos[1])
            if p.plnd_xy_dist_max > 0.0 and err > p.plnd_xy_dist_max:
                vz = 0.0
            elif -pl.meas_rel[2] > 0.35 and -pl.meas_rel[2] < 2.0 and not (p.plnd_options & 4):
                vmax = 0.5 * land
                vz = min(-0.1, -vmax + max(0.0, err * 100.0 * (vmax / 15.0)))
        return xy, vz, None, vff
