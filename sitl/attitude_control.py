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
        g = self._g
        q_sp = self.q_sp
        if self.yaw_rate_ff is not None:
            if self._yaw_sp is None:
                self._yaw_sp = quat_yaw(q)
            self._yaw_sp = math.remainder(self._yaw_sp + self.yaw_rate_ff * dt, 2.0 * math.pi)
            dpsi = self._yaw_sp - quat_yaw(q_sp)
            # rotate the target about world z: keeps its tilt, replaces its yaw
            q_sp = quat_mul((math.cos(0.5 * dpsi), 0.0, 0.0, math.sin(0.5 * dpsi)), q_sp)
        # q_err = q^-1 (x) q_sp, body frame
        ew, ex, ey, ez = quat_mul((q[0], -q[1], -q[2], -q[3]), q_sp)
        if ew < 0.0:
            ex, ey, ez = -ex, -ey, -ez
        rsx = 2.0 * g.att_p_rp * ex
        rsy = 2.0 * g.att_p_rp * ey
        rsz = 2.0 * g.att_p_yaw * ez
        if self.yaw_rate_ff is not None:
            rsz += self.yaw_rate_ff
        mrp, my = self._max_rp, self._max_y
        rsx = min(max(rsx, -mrp), mrp)
        rsy = min(max(rsy, -mrp), mrp)
        rsz = min(max(rsz, -my), my)
        self.rate_sp = (rsx, rsy, rsz)
        p, qq, r = w
        erx, ery, erz = rsx - p, rsy - qq, rsz - r
        if landed:
            # PX4 resets the rate integrators on the ground (no wind-up against the floor)
            self.reset_integrators()
        else:
            lim = g.integrator_limit
            self._ix = min(max(self._ix + g.rate_i_rp * erx * dt, -lim), lim)
            self._iy = min(max(self._iy + g.rate_i_rp * ery * dt, -lim), lim)
            self._iz = min(max(self._iz + g.rate_i_yaw * erz * dt, -lim), lim)
        if self._prev_w is None:
            dpx = dpy = 0.0
        else:
            dpx = (p - self._prev_w[0]) / dt
            dpy = (qq - self._prev_w[1]) / dt
        self._prev_w = (p, qq, r)
        alx = g.rate_p_rp * erx + self._ix - g.rate_d_rp * dpx
        aly = g.rate_p_rp * ery + self._iy - g.rate_d_rp * dpy
        alz = g.rate_p_yaw * erz + self._iz
        jx, jy, jz = self._jx, self._jy, self._jz
        tx = jx * alx + (jz - jy) * qq * r
        ty = jy * aly + (jx - jz) * r * p
        tz = jz * alz + (jy - jx) * p * qq
        uz = self._uz
        arm, tau = self.params.arm_m, self.params.torque_ratio_m
        f = mix(uz, tx, ty, tz, arm, tau, self._fmax)
        if not landed:
            # anti-windup as PX4's mixer saturation flags: an axis the rotors could not
            # deliver does not integrate (else yaw, the weak axis, winds up and overshoots)
            f1, f2, f3, f4 = f
            if abs(arm * (f4 - f2) - tx) > 0.01 * abs(tx) + 1e-6:
                self._ix -= g.rate_i_rp * erx * dt
            if abs(arm * (f1 - f3) - ty) > 0.01 * abs(ty) + 1e-6:
                self._iy -= g.rate_i_rp * ery * dt
            if abs(tau * (f1 - f2 + f3 - f4) - tz) > 0.01 * abs(tz) + 1e-6:
                self._iz -= g.rate_i_yaw * erz * dt
        return f
