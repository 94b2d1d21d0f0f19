"""The autopilot's own position / velocity controller (PX4 mc_pos_control-like cascade).

position error -> velocity setpoint (P) -> acceleration setpoint (PI) ->
thrust vector -> attitude (body z along the thrust vector, yaw held) +
normalized collective thrust.  Thrust scales the autopilot's hover-thrust
estimate by the required specific force, ``T = T_hover * |a + g e_z| / g``
(thesis (2.8)-(2.10): collective thrust along body z balances gravity in
hover); the vertical velocity integrator absorbs the nonlinearity of the
vehicle's thrust map (4.1).  Attitudes are (w, x, y, z) tuples of R_e_q;
plain float maths (this runs at the control rate in every lockstep landing).
"""

from __future__ import annotations

import math

from .nav import G_MPS2
from .params import HoldParams

Quat = tuple[float, float, float, float]


def quat_from_matrix_rows(r00: float, r01: float, r02: float, r10: float, r11: float, r12: float,
                          r20: float, r21: float, r22: float) -> Quat:
    """Shepperd's method; returns w >= 0."""
    tr = r00 + r11 + r22
    if tr > 0.0:
        s = math.sqrt(tr + 1.0) * 2.0
        q = (0.25 * s, (r21 - r12) / s, (r02 - r20) / s, (r10 - r01) / s)
    elif r00 > r11 and r00 > r22:
        s = math.sqrt(1.0 + r00 - r11 - r22) * 2.0
        q = ((r21 - r12) / s, 0.25 * s, (r01 + r10) / s, (r02 + r20) / s)
    elif r11 > r22:
        s = math.sqrt(1.0 + r11 - r00 - r22) * 2.0
        q = ((r02 - r20) / s, (r01 + r10) / s, 0.25 * s, (r12 + r21) / s)
    else:
        s = math.sqrt(1.0 + r22 - r00 - r11) * 2.0
        q = ((r10 - r01) / s, (r02 + r20) / s, (r12 + r21) / s, 0.25 * s)
    if q[0] < 0.0:
        q = (-q[0], -q[1], -q[2], -q[3])
    return q


def attitude_from_thrust_dir(tx: float, ty: float, tz: float, yaw_rad: float) -> Quat:
    """R_e_q whose body z is along (tx, ty, tz) and whose heading is ``yaw_rad`` (ENU)."""
    n = math.sqrt(tx * tx + ty * ty + tz * tz)
    zx, zy, zz = tx / n, ty / n, tz / n
    cx, cy = math.cos(yaw_rad), math.sin(yaw_rad)
    # y_b = z_b x x_c  (x_c = [cx, cy, 0])
    yx, yy, yz = -zz * cy, zz * cx, zx * cy - zy * cx
    m = math.sqrt(yx * yx + yy * yy + yz * yz)
    if m < 1e-6:
        return level_attitude(yaw_rad)
    yx, yy, yz = yx / m, yy / m, yz / m
    # x_b = y_b x z_b
    xx, xy, xz = yy * zz - yz * zy, yz * zx - yx * zz, yx * zy - yy * zx
    return quat_from_matrix_rows(xx, yx, zx, xy, yy, zy, xz, yz, zz)


def level_attitude(yaw_rad: float) -> Quat:
    return (math.cos(0.5 * yaw_rad), 0.0, 0.0, math.sin(0.5 * yaw_rad))


def cos_tilt(q: Quat) -> float:
    """R[2,2] of the rotation: cosine of the angle between body z and E up."""
    _, x, y, _ = q
    return 1.0 - 2.0 * (x * x + y * y)


class PositionController:
    """Holds a position / altitude, or flies given velocities, on the autopilot's estimate."""

    def __init__(self, params: HoldParams, hover_thrust: float) -> None:
        self.p = params
        self.hover_thrust = float(hover_thrust)
        self.ix = 0.0
        self.iy = 0.0
        self.iz = 0.0
        self.last_thrust = self.hover_thrust
        self._a_max = min(params.max_accel_xy_mps2, G_MPS2 * math.tan(math.radians(params.max_tilt_deg)))
        self._tan_tilt = math.tan(math.radians(params.max_tilt_deg))

    def reset(self) -> None:
        self.ix = self.iy = self.iz = 0.0

    def reset_xy(self) -> None:
        self.ix = self.iy = 0.0

    # ------------------------------------------------------------- vertical
    def vertical_accel(self, dt: float, vz_sp: float, vz: float) -> float:
        p = self.p
        vz_sp = min(max(vz_sp, -p.max_descent_mps), p.max_climb_mps)
        e = vz_sp - vz
        a = p.z_vel_kp * e + self.iz
        # anti-windup: integrate only while the output is not saturated in that direction
        if not ((a > G_MPS2 and e > 0) or (a < -0.8 * G_MPS2 and e < 0)):
            self.iz += p.z_vel_ki * e * dt
            self.iz = min(max(self.iz, -0.5 * G_MPS2), 0.5 * G_MPS2)
        return min(max(a, -0.8 * G_MPS2), G_MPS2)

    def z_to_vz(self, z_sp: float, z: float) -> float:
        p = self.p
        return min(max(p.z_kp * (z_sp - z), -p.max_descent_mps), p.max_climb_mps)

    # ------------------------------------------------------------- full 3D
    def update(
        self,
        dt: float,
        pos: list[float],
        vel: list[float],
        yaw_rad: float,
        *,
        xy_sp: tuple[float, float] | None,
        vz_sp: float,
        v_ff_xy: tuple[float, float] = (0.0, 0.0),
    ) -> tuple[Quat, float]:
        """(R_e_q target, thrust 0..1) for a horizontal position (or velocity) and a vertical rate."""
        p = self.p
        vx, vy = v_ff_xy
        if xy_sp is not None:
            vx += p.pos_kp * (xy_sp[0] - pos[0])
            vy += p.pos_kp * (xy_sp[1] - pos[1])
        sp = math.hypot(vx, vy)
        if sp > p.max_speed_xy_mps:
            k = p.max_speed_xy_mps / sp
            vx, vy = vx * k, vy * k
        ex, ey = vx - vel[0], vy - vel[1]
        ax = p.vel_kp * ex + self.ix
        ay = p.vel_kp * ey + self.iy
        a_n = math.hypot(ax, ay)
        a_max = self._a_max
        if a_n > a_max:
            ax, ay = ax * a_max / a_n, ay * a_max / a_n
        else:
            lim = 0.5 * a_max
            self.ix = min(max(self.ix + p.vel_ki * ex * dt, -lim), lim)
            self.iy = min(max(self.iy + p.vel_ki * ey * dt, -lim), lim)
        tz = G_MPS2 + self.vertical_accel(dt, vz_sp, vel[2])
        tz = max(tz, 0.1 * G_MPS2)
        h = math.hypot(ax, ay)
        if h > tz * self._tan_tilt:  # tilt limit: keep vertical, shrink horizontal
            s = tz * self._tan_tilt / h
            ax, ay = ax * s, ay * s
        thrust = self.hover_thrust * math.sqrt(ax * ax + ay * ay + tz * tz) / G_MPS2
        thrust = min(max(thrust, 0.0), 1.0)
        self.last_thrust = thrust
        return attitude_from_thrust_dir(ax, ay, tz, yaw_rad), thrust

    def thrust_for_climb(self, dt: float, vz_sp: float, vz: float, cos_tilt_: float) -> float:
        """Collective thrust for a vertical rate at a given tilt (ArduPilot angle mode)."""
        a_z = self.vertical_accel(dt, vz_sp, vz)
        c = max(cos_tilt_, 0.5)
        thrust = self.hover_thrust * (G_MPS2 + a_z) / G_MPS2 / c
        thrust = min(max(thrust, 0.0), 1.0)
        self.last_thrust = thrust
        return thrust
