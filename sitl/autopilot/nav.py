"""The autopilot's own navigation estimate, from the World's sensor readings only.

What the simulated autopilot *believes*, and therefore what it reports over
MAVLink and flies its own modes on.  It never reads ground truth.

- Attitude: gyro integration with a GPS-velocity-aided tilt correction (a
  velocity-aided attitude observer: the tilt coupling an EKF2 / EKF3 gets from
  fusing GPS velocity, as a fixed-gain loop) and a gyro-bias integral;
  Mahony accelerometer levelling on gravity only as the fallback without GPS
  velocity.  Yaw is pulled to the magnetometer alone, so the estimate carries
  the magnetometer yaw bias of (2.22); roll / pitch stay within a degree or so
  in manoeuvring flight (GPS velocity noise and gyro bias), as a real
  autopilot's do -- the accelerometer alone cannot tell tilt from acceleration.
  GPS velocity is fused against the observer's state ``gps_delay_s`` ago
  (EKF2_GPS_DELAY-style delayed fusion) for receivers with latency.
- Position / velocity: accelerometer-driven prediction in E, fixed-gain
  corrections from GPS position / velocity (so it carries the GPS random-walk
  bias of (2.23), as a real EKF does: fine for rendezvous, not for the last metre).
- Altitude: baro-referenced (PX4 EKF2_HGT_REF = baro, ArduPilot EK3_SRC1_POSZ = baro),
  so it carries the drifting baro bias of (2.24); GPS only helps vertical velocity.

Pure python-float quaternion maths on the hot path (one update per IMU
sample): scipy ``Rotation`` is built only when a :class:`NavState` is asked for.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from companion.frames import GeoRef, wrap_pi
from sitl.fast_rotation import rotation_from_quat_wxyz

from .params import NavParams

G_MPS2 = 9.80665


def _qmul(a: tuple[float, float, float, float], b: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


def _qnorm(q: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
    w, x, y, z = q
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if w < 0.0:
        n = -n
    return (w / n, x / n, y / n, z / n)


def _qmul_unit(a: tuple[float, float, float, float], b: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
    """``_qnorm(_qmul(a, b))`` in one call (the same operations): the IMU-rate attitude steps."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    w = aw * bw - ax * bx - ay * by - az * bz
    x = aw * bx + ax * bw + ay * bz - az * by
    y = aw * by - ax * bz + ay * bw + az * bx
    z = aw * bz + ax * by - ay * bx + az * bw
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if w < 0.0:
        n = -n
    return (w / n, x / n, y / n, z / n)


def _qexp(wx: float, wy: float, wz: float, dt: float) -> tuple[float, float, float, float]:
    """Quaternion of a rotation by body rate (wx, wy, wz) over dt."""
    ang = math.sqrt(wx * wx + wy * wy + wz * wz) * dt
    if ang < 1e-12:
        return (1.0, 0.5 * wx * dt, 0.5 * wy * dt, 0.5 * wz * dt)
    s = math.sin(0.5 * ang) / (ang / dt)
    return (math.cos(0.5 * ang), wx * s, wy * s, wz * s)


def _rot_body_to_e(q: tuple[float, float, float, float], v: tuple[float, float, float]) -> tuple[float, float, float]:
    w, x, y, z = q
    vx, vy, vz = v
    # v' = v + 2w (u x v) + 2 u x (u x v), u = (x, y, z)
    tx = 2.0 * (y * vz - z * vy)
    ty = 2.0 * (z * vx - x * vz)
    tz = 2.0 * (x * vy - y * vx)
    return (
        vx + w * tx + (y * tz - z * ty),
        vy + w * ty + (z * tx - x * tz),
        vz + w * tz + (x * ty - y * tx),
    )


def _e_to_body(q: tuple[float, float, float, float], v: tuple[float, float, float]) -> tuple[float, float, float]:
    """R_e_q^T v: an E vector expressed in body axes."""
    w, x, y, z = q
    return _rot_body_to_e((w, -x, -y, -z), v)


def _up_in_body(q: tuple[float, float, float, float]) -> tuple[float, float, float]:
    """R_e_q^T e_z: the E 'up' axis expressed in body axes (third row of R)."""
    w, x, y, z = q
    return (2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y))


def _yaw(q: tuple[float, float, float, float]) -> float:
    w, x, y, z = q
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def _from_euler_zyx(yaw: float, pitch: float, roll: float) -> tuple[float, float, float, float]:
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    return _qnorm((
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    ))


@dataclass(frozen=True, eq=False)
class NavState:
    """The autopilot's estimate at ``t_s`` (ENU / FLU, SI; local frame about ``origin``)."""

    t_s: float
    attitude_valid: bool
    position_valid: bool
    R_e_q: Rotation
    rates_q_radps: np.ndarray  # gyro minus estimated bias
    p_e_m: np.ndarray          # horizontal from GPS, z = baro altitude above origin
    v_e_mps: np.ndarray
    a_e_mps2: np.ndarray       # estimated inertial acceleration (gravity removed)
    gyro_bias_q_radps: np.ndarray
    origin: GeoRef

    @property
    def alt_m(self) -> float:
        return float(self.p_e_m[2])

    @property
    def yaw_rad(self) -> float:
        return float(self.R_e_q.as_euler("ZYX")[0])


class NavEstimator:
    """Feed it readings (``on_imu``, ``on_mag``, ``on_gps``, ``on_baro``) in time order."""

    def __init__(self, params: NavParams, origin: GeoRef) -> None:
        self.p = params
        self.origin = origin
        self.t_s = 0.0
        self.q: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)  # w, x, y, z of R_e_q
        self.bias = [0.0, 0.0, 0.0]
        self.rates = (0.0, 0.0, 0.0)
        self.pos = [0.0, 0.0, 0.0]
        self.vel = [0.0, 0.0, 0.0]
        self.acc = (0.0, 0.0, 0.0)
        self.attitude_valid = False
        self.horizontal_valid = False
        self.vertical_valid = False
        self._pending_accel: tuple[float, float, float] | None = None
        self._t_imu: float | None = None
        self._t_mag: float | None = None
        self._t_gps: float | None = None
        self._t_baro: float | None = None
        self.rejected = 0  # non-finite readings dropped
        self.gps_rejected = 0  # fixes outside the innovation gate
        self.gps_resets = 0
        self._gps_reject_since: float | None = None
        self.level_start = False  # initialise roll / pitch to level instead of from the accelerometer
        # GPS-velocity-aided tilt (see on_gps): an inertial velocity integrated from the
        # accelerometer on the estimated attitude, the specific force (E) summed over the
        # current GPS interval, and the tilt correction rate (E x, y) held until the next fix.
        self._va: list[float] | None = None
        self._F = [0.0, 0.0, 0.0]  # running integral of the specific force (E, observer heading)
        self._Ft = 0.0
        # (t, v_a - shift, F, Ft) per IMU sample, so a fix is compared with the observer as it
        # was gps_delay_s ago (EKF2_GPS_DELAY-style delayed fusion); ``shift`` = the corrections
        # since, so one correction moves the whole history in O(1)
        self._hist: deque[tuple[float, ...]] = deque(maxlen=4096)
        self._shift = [0.0, 0.0, 0.0]
        self._F_fix = (0.0, 0.0, 0.0, 0.0)  # F, Ft at the previous fused (delayed) instant
        self._wc = (0.0, 0.0)
        self._t_vel_aid: float | None = None
        # Heading offset of the tilt observer's frame from the reported (magnetometer) yaw,
        # learnt from GPS velocity in accelerations. Never applied to the reported attitude
        # (yaw keeps the magnetometer bias of (2.22)); without it a 10 deg yaw bias times a
        # 3 m/s^2 manoeuvre would read as 3 deg of tilt error.
        self.heading_offset_rad = 0.0
        self._heading_var = params.heading_sigma0_rad ** 2
        self._hc, self._hs = 1.0, 0.0
        self.vel_aid_rejected = 0  # GPS velocity fixes too far from the prediction to steer the tilt

    # ---------------------------------------------------------------- inputs
    def on_imu(self, t_s: float, accel_q: np.ndarray, gyro_q: np.ndarray) -> None:
        ax, ay, az = accel_q.tolist() if hasattr(accel_q, "tolist") else (float(v) for v in accel_q)
        gx, gy, gz = gyro_q.tolist() if hasattr(gyro_q, "tolist") else (float(v) for v in gyro_q)
        if not math.isfinite(ax + ay + az + gx + gy + gz):  # any NaN / inf makes the sum non-finite
            self.rejected += 1
            return
        self.t_s = t_s
        if not self.attitude_valid:
            self._pending_accel = (ax, ay, az)
            self._t_imu = t_s
            self.rates = (gx, gy, gz)
            return
        dt = t_s - self._t_imu if self._t_imu is not None else 0.0
        self._t_imu = t_s
        if dt <= 0.0 or dt > 0.5:
            return
        p = self.p
        bx, by, bz = self.bias
        cx = cy = cz = 0.0
        fn = math.sqrt(ax * ax + ay * ay + az * az)
        aided = self._t_vel_aid is not None and t_s - self._t_vel_aid < p.vel_aid_timeout_s
        if not aided and fn > 1e-3 and abs(fn - G_MPS2) < p.accel_gate_frac * G_MPS2:
            # Fallback without GPS velocity (before the first fix, GPS lost): Mahony levelling on
            # gravity alone. A multirotor's accelerometer (thrust along body z) says "level"
            # whenever it accelerates, so this is only right in steady flight; the gate keeps
            # it out of hard manoeuvres.
            mx, my, mz = ax / fn, ay / fn, az / fn
            ux, uy, uz = _up_in_body(self.q)
            ex = my * uz - mz * uy
            ey = mz * ux - mx * uz
            ez = mx * uy - my * ux
            cx, cy, cz = p.att_kp * ex, p.att_kp * ey, p.att_kp * ez
            # gyro bias integral (bias estimate moves against the persistent error)
            bx -= p.att_ki * ex * dt
            by -= p.att_ki * ey * dt
            bz -= p.att_ki * ez * dt
            self.bias = [bx, by, bz]
        elif aided:
            # GPS-aided tilt correction (rate in E, horizontal axes: yaw stays the magnetometer's).
            wcx, wcy = self._wc
            if wcx != 0.0 or wcy != 0.0:
                h = 0.5 * dt
                self.q = w, x, y, z = _qmul_unit((1.0, wcx * h, wcy * h, 0.0), self.q)
                kb = p.att_vel_ki * dt  # gyro bias learns from the same correction (Mahony integral)
                # (cbx, cby, cbz) = _e_to_body(q, (wcx, wcy, 0)), written out
                x, y, z = -x, -y, -z
                vz = 0.0
                tx = 2.0 * (y * vz - z * wcy)
                ty = 2.0 * (z * wcx - x * vz)
                tz = 2.0 * (x * wcy - y * wcx)
                bx -= kb * (wcx + w * tx + (y * tz - z * ty))
                by -= kb * (wcy + w * ty + (z * tx - x * tz))
                bz -= kb * (vz + w * tz + (x * ty - y * tx))
                self.bias = [bx, by, bz]
        wx, wy, wz = gx - bx, gy - by, gz - bz
        self.rates = (wx, wy, wz)
        self.q = w, x, y, z = _qmul_unit(self.q, _qexp(wx + cx, wy + cy, wz + cz, dt))
        # Translational prediction with the specific force rotated into E (_rot_body_to_e written out).
        tx = 2.0 * (y * az - z * ay)
        ty = 2.0 * (z * ax - x * az)
        tz = 2.0 * (x * ay - y * ax)
        fx = ax + w * tx + (y * tz - z * ty)
        fy = ay + w * ty + (z * tx - x * tz)
        fz = az + w * tz + (x * ty - y * tx)
        az_e = fz - G_MPS2
        self.acc = (fx, fy, az_e)
        va = self._va
        if va is not None:
            # the tilt observer integrates in its own heading (reported yaw + learnt offset)
            hc, hs = self._hc, self._hs
            hx, hy = hc * fx - hs * fy, hs * fx + hc * fy
            va[0] += hx * dt
            va[1] += hy * dt
            va[2] += az_e * dt
            F = self._F
            F[0] += hx * dt
            F[1] += hy * dt
            F[2] += fz * dt
            self._Ft += dt
            sh = self._shift
            self._hist.append((t_s, va[0] - sh[0], va[1] - sh[1], va[2] - sh[2], F[0], F[1], F[2], self._Ft))
        if self.horizontal_valid or self.vertical_valid:
            pos, vel = self.pos, self.vel
            v0, v1, v2 = vel
            pos[0] += v0 * dt + 0.5 * fx * dt * dt
            pos[1] += v1 * dt + 0.5 * fy * dt * dt
            pos[2] += v2 * dt + 0.5 * az_e * dt * dt
            vel[0] = v0 + fx * dt
            vel[1] = v1 + fy * dt
            vel[2] = v2 + az_e * dt

    def on_mag(self, t_s: float, yaw_enu_rad: float) -> None:
        y = float(yaw_enu_rad)
        if not math.isfinite(y):
            self.rejected += 1
            return
        if not self.attitude_valid:
            if self._pending_accel is None:
                return
            ax, ay, az = self._pending_accel
            if self.level_start:
                # the scenario starts in steady flight, level: a filter that has been running
                # would know it; one accelerometer sample in a gust would not
                roll = pitch = 0.0
            else:
                roll = math.atan2(ay, az)
                pitch = math.atan2(-ax, math.hypot(ay, az))
            self.q = _from_euler_zyx(y, pitch, roll)
            self.attitude_valid = True
            self._t_mag = t_s
            return
        dt = t_s - self._t_mag if self._t_mag is not None else 0.0
        self._t_mag = t_s
        if dt <= 0.0 or dt > 1.0:
            return
        err = wrap_pi(y - _yaw(self.q))
        ang = self.p.mag_kp * err * dt
        # rotate about the inertial up axis: left-multiply
        self.q = _qmul_unit((math.cos(0.5 * ang), 0.0, 0.0, math.sin(0.5 * ang)), self.q)

    def on_gps(self, t_s: float, p_e_m: np.ndarray, v_e_mps: np.ndarray | None) -> None:
        px, py, pz = float(p_e_m[0]), float(p_e_m[1]), float(p_e_m[2])
        vv = None
        if v_e_mps is not None:
            vv = (float(v_e_mps[0]), float(v_e_mps[1]), float(v_e_mps[2]))
            if not all(math.isfinite(v) for v in vv):
                vv = None
        if not all(math.isfinite(v) for v in (px, py, pz)):
            self.rejected += 1
            return
        if not self.horizontal_valid:
            self.pos[0], self.pos[1] = px, py
            if vv is not None:
                self.vel[0], self.vel[1] = vv[0], vv[1]
            if not self.vertical_valid:  # no baro yet: start from GPS height
                self.pos[2] = pz
                if vv is not None:
                    self.vel[2] = vv[2]
            self.horizontal_valid = True
            self._t_gps = t_s
            return
        dt = min(max(t_s - (self._t_gps or t_s), 0.0), 1.0)
        self._t_gps = t_s
        p = self.p
        self._vel_aid(t_s, vv)
        innov = math.hypot(px - self.pos[0], py - self.pos[1])
        if innov > p.gps_gate_m:
            # a glitch (or a jump of the bias): not fused; after gps_reset_s of rejections the
            # filter gives in and resets to GPS, as PX4's EKF2 does -- the estimate then jumps
            if self._gps_reject_since is None:
                self._gps_reject_since = t_s
            self.gps_rejected += 1
            if t_s - self._gps_reject_since < p.gps_reset_s:
                if vv is not None:  # velocity is still consistent: keep fusing it
                    for i in range(3):
                        g = p.gps_vel_gain if i < 2 else p.gps_vz_gain
                        self.vel[i] += g * (vv[i] - self.vel[i])
                return
            self.pos[0], self.pos[1] = px, py
            self.gps_resets += 1
            self._gps_reject_since = None
            return
        self._gps_reject_since = None
        for i in range(2):
            d = (px, py)[i] - self.pos[i]
            self.pos[i] += p.gps_pos_gain * d
            self.vel[i] += p.gps_pos_to_vel_gain * d * dt
            if vv is not None:
                self.vel[i] += p.gps_vel_gain * (vv[i] - self.vel[i])
        if vv is not None:
            self.vel[2] += p.gps_vz_gain * (vv[2] - self.vel[2])

    def _vel_aid(self, t_s: float, vv: tuple[float, float, float] | None) -> None:
        """Tilt from GPS velocity: a velocity-aided attitude observer (the INS/GPS coupling of an EKF).

        ``_va`` is integrated from the accelerometer rotated by the estimated attitude, so a tilt
        error phi (R_est = exp([phi]x) R) makes it drift at phi x f_e. The innovation
        e_v = v_gps - v_a over one GPS interval is therefore -(phi x f_e) T, and
        f_e x e_v / |f_e|^2 points along -phi (its part normal to f_e): the correction rate
        k (f_e x e_v) / |f_e|^2 rotates the estimate back, in step with the accelerometer
        (no lagging "GPS acceleration" reference). Error dynamics per axis:
        s^2 + att_vel_kv s + att_vel_kp = 0 (0.84 rad/s, damping 1.3 by default: GPS velocity noise, not the gyro, limits tilt).
        Only the E x / y components are applied: yaw stays on the magnetometer (its bias (2.22)).
        """
        p = self.p
        if vv is None or p.att_vel_kp <= 0.0:
            return
        last = self._t_vel_aid
        va = self._va
        self._t_vel_aid = t_s
        # the observer as it was when the fix was measured (gps_delay_s ago)
        hist = self._hist
        t_meas = t_s - p.gps_delay_s
        while len(hist) > 1 and hist[1][0] <= t_meas + 1e-9:
            hist.popleft()
        then = hist[0] if hist else None
        if va is None or last is None or t_s - last > p.vel_aid_timeout_s:
            self._restart_vel_aid(vv, then)  # first fix, GPS gap
            return
        if then is None or abs(then[0] - t_meas) > 0.05 or then[7] <= self._F_fix[3]:
            return  # not gps_delay_s of history yet: keep integrating, fuse a later fix
        T = then[7] - self._F_fix[3]
        sh = self._shift
        ex, ey, ez = vv[0] - (then[1] + sh[0]), vv[1] - (then[2] + sh[1]), vv[2] - (then[3] + sh[2])
        fx, fy, fz = ((then[4] - self._F_fix[0]) / T, (then[5] - self._F_fix[1]) / T,
                      (then[6] - self._F_fix[2]) / T)
        self._F_fix = (then[4], then[5], then[6], then[7])
        if ex * ex + ey * ey + ez * ez > p.vel_aid_gate_mps ** 2:
            # a velocity glitch (or a reset) must not tip the attitude over: restart from GPS
            self.vel_aid_rejected += 1
            self._restart_vel_aid(vv, then)
            return
        # Heading offset first (a scalar Kalman step): a heading error h of the observer's frame
        # makes v_a drift at h e_z x f_h, i.e. along u = e_z x f_h / |f_h|, by about
        # tau |f_h| h (tau = 1 / att_vel_kv, the memory of v_a). Tilt errors move v_a in any
        # horizontal direction, so along u the innovation is shared by their variances: while
        # the heading is uncertain (start, no manoeuvres yet) it goes to the heading, not into
        # a wrong tilt; in steady flight (f_h = 0: acceleration is what makes heading visible)
        # the heading stays put and its variance grows.
        self._heading_var = min(self._heading_var + p.heading_q_rad2ps * T, p.heading_sigma0_rad ** 2)
        fh = math.hypot(fx, fy)
        if fh > 0.05 and p.heading_sigma0_rad > 0.0:
            ux, uy = -fy / fh, fx / fh
            e_par = ex * ux + ey * uy
            H = fh / p.att_vel_kv
            P = self._heading_var
            R = p.vel_aid_noise_mps ** 2 + (G_MPS2 * p.tilt_sigma_rad / p.att_vel_kv) ** 2
            S = H * H * P + R
            K = P * H / S
            dh = max(-0.05, min(0.05, K * e_par))  # one fix never swings the heading far
            h = max(-p.heading_max_rad, min(p.heading_max_rad, self.heading_offset_rad + dh))
            self.heading_offset_rad = h
            self._hc, self._hs = math.cos(h), math.sin(h)
            self._heading_var = max(P * R / S, 1e-6)
            # what the heading explained is not a tilt error
            rem = e_par * (1.0 - K * H)
            ex += (rem - e_par) * ux
            ey += (rem - e_par) * uy
        k = 1.0 - math.exp(-p.att_vel_kv * T)  # rate gain: the same loop at any GPS rate
        for i, e in enumerate((ex, ey, ez)):
            va[i] += k * e
            sh[i] += k * e
        f2 = fx * fx + fy * fy + fz * fz
        if f2 < 1.0:  # free fall: no direction to steer by
            self._wc = (0.0, 0.0)
            return
        kk = p.att_vel_kp / f2
        wcx = kk * (fy * ez - fz * ey)
        wcy = kk * (fz * ex - fx * ez)
        lim = p.att_vel_max_rate_radps
        n = math.hypot(wcx, wcy)
        if n > lim:
            wcx, wcy = wcx * lim / n, wcy * lim / n
        # back from the observer's heading into the reported attitude's E axes
        hc, hs = self._hc, self._hs
        self._wc = (hc * wcx + hs * wcy, -hs * wcx + hc * wcy)

    def _restart_vel_aid(self, vv: tuple[float, float, float], then: tuple[float, ...] | None) -> None:
        """v_a := the fix (it describes the vehicle gps_delay_s ago: close enough to start from);
        the history moves with it (the same jump through ``shift``), so fusion resumes at once."""
        if self._va is None:
            self._va = list(vv)
            self._hist.clear()
            self._shift = [0.0, 0.0, 0.0]
        else:
            for i in range(3):
                d = vv[i] - self._va[i]
                self._va[i] += d
                self._shift[i] += d
        self._F_fix = then[4:8] if then is not None else (self._F[0], self._F[1], self._F[2], self._Ft)
        self._wc = (0.0, 0.0)

    def on_baro(self, t_s: float, alt_m: float) -> None:
        a = float(alt_m)
        if not math.isfinite(a):
            self.rejected += 1
            return
        if not self.vertical_valid:
            self.pos[2] = a
            self.vertical_valid = True
            self._t_baro = t_s
            return
        dt = min(max(t_s - (self._t_baro or t_s), 0.0), 1.0)
        self._t_baro = t_s
        d = a - self.pos[2]
        self.pos[2] += self.p.baro_gain * d
        self.vel[2] += self.p.baro_to_vz_gain * d * dt

    # ---------------------------------------------------------------- outputs
    @property
    def valid(self) -> bool:
        return self.attitude_valid and self.horizontal_valid and self.vertical_valid

    def yaw(self) -> float:
        return _yaw(self.q)

    def state(self) -> NavState:
        w, x, y, z = self.q
        return NavState(
            t_s=self.t_s,
            attitude_valid=self.attitude_valid,
            position_valid=self.horizontal_valid and self.vertical_valid,
            R_e_q=rotation_from_quat_wxyz(w, x, y, z),  # = Rotation.from_quat([x, y, z, w]), cheaper
            rates_q_radps=np.array(self.rates),
            p_e_m=np.array(self.pos),
            v_e_mps=np.array(self.vel),
            a_e_mps2=np.array(self.acc),
            gyro_bias_q_radps=np.array(self.bias),
            origin=self.origin,
        )
