"""PX4-like low-level attitude controller: attitude quaternion + normalized thrust -> rotor thrusts.

This is the "well tuned" inner loop the thesis relies on (4.1: the Pelican's
low-level processor tracks roll, pitch, yaw rate and collective thrust).  It is
a cascade as in PX4's mc_att_control / mc_rate_control:

* attitude: rate setpoint = K_att * 2 * vec(q_err), q_err = q^-1 (x) q_sp
  (shortest way), yaw with its own, lower gain; rates clipped to the limits;
* rate: angular acceleration = P (rate error) + I - D (rate change); torque =
  J * that + w x J w (gyroscopic feed-forward), then the mixer (2.11) inverse.

Collective thrust is the thrust map (4.1) of the normalized command; there is
no tilt compensation here (as in PX4: that is the position controller's job),
so a held tilt at thrust T gives horizontal acceleration T sin(tilt) / m.

API::

    ctl = AttitudeController(params)
    ctl.set_target(q_sp_wxyz, thrust_norm, yaw_rate_radps=None)
    ctl.set_motors_off()
    fc = ctl.update(q_wxyz, w_q, dt, landed)   # -> 4 rotor thrust commands, N
"""

from __future__ import annotations

import math

from sitl.vehicle import VehicleParams, mix, quat_mul, quat_yaw


class AttitudeController:
    """Tracks a commanded attitude and collective thrust; plain floats (runs at ~250 Hz)."""

    def __init__(self, params: VehicleParams) -> None:
        self.params = params
        g = params.attitude
        self._g = g
        self._jx, self._jy, self._jz = params.inertia_kgm2
        self._fmax = params.max_thrust_n / 4.0
        self._max_rp = math.radians(g.max_rate_rp_dps)
        self._max_y = math.radians(g.max_rate_yaw_dps)
        self._k_att_rp = 2.0 * g.att_p_rp  # rate setpoint per unit quaternion-vector error
        self._k_att_y = 2.0 * g.att_p_yaw
        self._arm = params.arm_m
        self._tau = params.torque_ratio_m
        # the rate-loop gains as plain attributes (update runs at the attitude rate)
        self._kp_rp, self._ki_rp, self._kd_rp = g.rate_p_rp, g.rate_i_rp, g.rate_d_rp
        self._kp_y, self._ki_y = g.rate_p_yaw, g.rate_i_yaw
        self._ilim = g.integrator_limit
        self.q_sp: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
        self.thrust_norm = 0.0
        self._uz = 0.0
        self.yaw_rate_ff: float | None = None
        self._yaw_sp: float | None = None  # integrated yaw target in yaw-rate mode
        self.motors_on = False
        self._ix = self._iy = self._iz = 0.0
        self._prev_w: tuple[float, float, float] | None = None
        self.rate_sp = (0.0, 0.0, 0.0)

    def set_target(self, q_sp_wxyz: tuple[float, float, float, float], thrust_norm: float,
                   yaw_rate_radps: float | None = None) -> None:
        """New attitude target.  With ``yaw_rate_radps`` the yaw of ``q_sp`` is replaced by a
        yaw target that integrates that rate (roll and pitch of ``q_sp`` are kept)."""
        w, x, y, z = q_sp_wxyz
        n = math.sqrt(w * w + x * x + y * y + z * z)
        if not (n > 0.5 and math.isfinite(n)) or not math.isfinite(thrust_norm):
            return  # refuse garbage; keep the previous target
        self.q_sp = (w / n, x / n, y / n, z / n)
        self.thrust_norm = min(max(thrust_norm, 0.0), 1.0)
        self._uz = self.params.thrust_n(self.thrust_norm)  # (4.1), once per command
        if yaw_rate_radps is None or not math.isfinite(yaw_rate_radps):
            self.yaw_rate_ff = None
            self._yaw_sp = None
        else:
            self.yaw_rate_ff = float(yaw_rate_radps)
        self.motors_on = True

    def set_motors_off(self) -> None:
        self.motors_on = False
        self.thrust_norm = 0.0
        self._uz = 0.0
        self.reset_integrators()

    def reset_integrators(self) -> None:
        self._ix = self._iy = self._iz = 0.0

    def update(self, q: list[float], w: list[float], dt: float, landed: bool) -> tuple[float, float, float, float]:
        """Rotor thrust commands (N) for the current attitude ``q`` (w,x,y,z) and rates ``w``."""
        if not self.motors_on:
            self._prev_w = None
            return (0.0, 0.0, 0.0, 0.0)
        sw, sx, sy, sz = self.q_sp
        yff = self.yaw_rate_ff
        if yff is not None:
            if self._yaw_sp is None:
                self._yaw_sp = quat_yaw(q)
            self._yaw_sp = math.remainder(self._yaw_sp + yff * dt, 2.0 * math.pi)
            dpsi = self._yaw_sp - quat_yaw(self.q_sp)
            # rotate the target about world z: keeps its tilt, replaces its yaw
            sw, sx, sy, sz = quat_mul((math.cos(0.5 * dpsi), 0.0, 0.0, math.sin(0.5 * dpsi)), self.q_sp)
        # q_err = q^-1 (x) q_sp in the body frame (vector part only is needed, plus the sign of w)
        qw, qx, qy, qz = q
        ew = qw * sw + qx * sx + qy * sy + qz * sz
        ex = qw * sx - qx * sw - qy * sz + qz * sy
        ey = qw * sy + qx * sz - qy * sw - qz * sx
        ez = qw * sz - qx * sy + qy * sx - qz * sw
        k_rp, k_y = self._k_att_rp, self._k_att_y
        if ew < 0.0:
            k_rp, k_y = -k_rp, -k_y
        rsx = k_rp * ex
        rsy = k_rp * ey
        rsz = k_y * ez
        if yff is not None:
            rsz += yff
        mrp, my = self._max_rp, self._max_y
        rsx = mrp if rsx > mrp else (-mrp if rsx < -mrp else rsx)
        rsy = mrp if rsy > mrp else (-mrp if rsy < -mrp else rsy)
        rsz = my if rsz > my else (-my if rsz < -my else rsz)
        self.rate_sp = (rsx, rsy, rsz)
        p, qq, r = w
        erx, ery, erz = rsx - p, rsy - qq, rsz - r
        ki_rp, ki_y = self._ki_rp, self._ki_y
        if landed:
            # PX4 resets the rate integrators on the ground (no wind-up against the floor)
            self._ix = self._iy = self._iz = 0.0
        else:
            lim = self._ilim
            ix = self._ix + ki_rp * erx * dt
            iy = self._iy + ki_rp * ery * dt
            iz = self._iz + ki_y * erz * dt
            self._ix = lim if ix > lim else (-lim if ix < -lim else ix)
            self._iy = lim if iy > lim else (-lim if iy < -lim else iy)
            self._iz = lim if iz > lim else (-lim if iz < -lim else iz)
        pw = self._prev_w
        if pw is None:
            dpx = dpy = 0.0
        else:
            dpx = (p - pw[0]) / dt
            dpy = (qq - pw[1]) / dt
        self._prev_w = (p, qq, r)
        kp_rp, kd_rp = self._kp_rp, self._kd_rp
        alx = kp_rp * erx + self._ix - kd_rp * dpx
        aly = kp_rp * ery + self._iy - kd_rp * dpy
        alz = self._kp_y * erz + self._iz
        jx, jy, jz = self._jx, self._jy, self._jz
        tx = jx * alx + (jz - jy) * qq * r
        ty = jy * aly + (jx - jz) * r * p
        tz = jz * alz + (jy - jx) * p * qq
        arm, tau = self._arm, self._tau
        f = mix(self._uz, tx, ty, tz, arm, tau, self._fmax)
        if not landed:
            # anti-windup as PX4's mixer saturation flags: an axis the rotors could not
            # deliver does not integrate (else yaw, the weak axis, winds up and overshoots)
            f1, f2, f3, f4 = f
            if abs(arm * (f4 - f2) - tx) > 0.01 * abs(tx) + 1e-6:
                self._ix -= ki_rp * erx * dt
            if abs(arm * (f1 - f3) - ty) > 0.01 * abs(ty) + 1e-6:
                self._iy -= ki_rp * ery * dt
            if abs(tau * (f1 - f2 + f3 - f4) - tz) > 0.01 * abs(tz) + 1e-6:
                self._iz -= ki_y * erz * dt
        return f
