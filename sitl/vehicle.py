"""Quadrotor parameters, thrust map, mixer (2.11) and rigid-body dynamics (2.5)-(2.16).

API::

    load_vehicle(name_or_path) -> VehicleParams     # config/vehicles/<name>.yaml
    VehicleParams.thrust_n(thrust_norm) -> float    # collective thrust map (4.1)
    VehicleParams.thrust_norm_for(thrust_n) -> float
    VehicleParams.hover_thrust_norm(g) -> float
    mix(uz, mx, my, mz, arm, tau) -> (f1, f2, f3, f4)      # inverse of (2.8)+(2.11)
    RigidBody(params, g)          # state + step(h, f_cmd, wind_e, dist_f_e, dist_m_q)

Rotor layout (FLU body, so that (2.11) holds literally): rotor 1 at -x, rotor 3
at +x, rotor 2 at -y, rotor 4 at +y; rotors 1 and 3 react with +z torque.
Then M_t = [d(f4 - f2), d(f1 - f3), tau(f1 - f2 + f3 - f4)].

Drag (2.13)-(2.14): the thesis applies the body drag coefficients rotated into
E to the E-frame airspeed; we apply them to the body-frame airspeed and rotate
the force back.  Both agree for level flight; ours stays dissipative at any
attitude (a rotated coefficient vector can have negative components).

The inner loop is plain-float Python on purpose: for 3-vectors it is several
times faster than numpy or scipy ``Rotation`` and allocates nothing.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path

from config.loader import ConfigError, load_config, param, resolve

Vec3 = tuple[float, float, float]
_sqrt, _sin, _cos = math.sqrt, math.sin, math.cos  # module-level: one lookup less in RigidBody.step


@dataclass(frozen=True)
class AttitudeGains:
    """PX4-like cascaded attitude (P on quaternion error) and rate (PID) controller gains."""

    att_p_rp: float = param(6.5, min=0.0, max=50.0, unit="1/s", doc="MC_ROLL_P / MC_PITCH_P")
    att_p_yaw: float = param(2.8, min=0.0, max=50.0, unit="1/s", doc="MC_YAW_P")
    rate_p_rp: float = param(18.0, min=0.0, max=500.0, unit="1/s")
    rate_i_rp: float = param(10.0, min=0.0, max=500.0, unit="1/s^2")
    rate_d_rp: float = param(0.3, min=0.0, max=10.0, unit="")
    rate_p_yaw: float = param(8.0, min=0.0, max=500.0, unit="1/s")
    rate_i_yaw: float = param(0.5, min=0.0, max=500.0, unit="1/s^2")
    max_rate_rp_dps: float = param(220.0, min=1.0, max=2000.0, unit="deg/s")
    max_rate_yaw_dps: float = param(200.0, min=1.0, max=2000.0, unit="deg/s")
    integrator_limit: float = param(5.0, min=0.0, max=100.0, unit="rad/s^2")


@dataclass(frozen=True)
class VehicleParams:
    """Rigid-body and rotor parameters of (2.5)-(2.16), with the thrust map of (4.1)."""

    name: str = "pelican"
    mass_kg: float = param(1.6, min=0.05, max=50.0, unit="kg")
    inertia_kgm2: Vec3 = (0.0347, 0.0347, 0.0977)
    arm_m: float = param(0.21, min=0.01, max=2.0, unit="m", doc="d in (2.11)")
    torque_ratio_m: float = param(0.016, min=0.0, max=1.0, unit="m", doc="tau in (2.11): yaw torque / thrust")
    # (4.1): collective thrust u_z = a2 c^2 + a1 c + a0 for normalized command c in 0..1
    thrust_map_n: Vec3 = (23.133, 21.646, -0.492)
    motor_tau_s: float = param(0.05, min=0.001, max=1.0, unit="s", doc="first-order motor time constant")
    drag_trans: Vec3 = (0.10, 0.10, 0.15)  # mu^t, N/(m/s)^2 per body axis (2.13)
    drag_rot: Vec3 = (0.003, 0.003, 0.003)  # mu^r, N m/(rad/s)^2 (2.14)
    # Rotor (induced) drag, linear in body-axis airspeed, N/(m/s).  The thesis omits it (2.2.1,
    # "Omitted Dynamics") so the default is 0: calm air then gives almost no aerodynamic
    # damping at low speed, the strict case for a tracking controller.
    drag_linear: Vec3 = (0.0, 0.0, 0.0)
    gear_height_m: float = param(0.12, min=0.0, max=2.0, unit="m", doc="CG height above the feet")
    attitude: AttitudeGains = field(default_factory=AttitudeGains)

    def __post_init__(self) -> None:
        if min(self.inertia_kgm2) <= 0:
            raise ValueError(f"inertia_kgm2 must be positive, got {list(self.inertia_kgm2)}")
        if min(self.drag_trans) < 0 or min(self.drag_rot) < 0 or min(self.drag_linear) < 0:
            raise ValueError("drag coefficients must be >= 0")
        if self.thrust_n(1.0) <= 0:
            raise ValueError("thrust_map_n gives no thrust at full command")
        a2, a1, _ = self.thrust_map_n
        # the map must be increasing on 0..1 so it can be inverted
        if a1 < 0 or 2 * a2 + a1 < 0:
            raise ValueError(f"thrust_map_n {list(self.thrust_map_n)} must increase on 0..1")

    # ---- thrust map (4.1) -------------------------------------------------
    def thrust_n(self, thrust_norm: float) -> float:
        """Collective thrust (N) for a normalized command (4.1); never negative."""
        c = min(max(thrust_norm, 0.0), 1.0)
        a2, a1, a0 = self.thrust_map_n
        return max(a2 * c * c + a1 * c + a0, 0.0)

    def thrust_norm_for(self, thrust_n: float) -> float:
        """Inverse of :meth:`thrust_n`, clipped to 0..1 (what a height controller sends)."""
        a2, a1, a0 = self.thrust_map_n
        t = thrust_n - a0
        if abs(a2) < 1e-12:
            c = t / a1
        else:
            disc = a1 * a1 + 4.0 * a2 * t
            c = (-a1 + math.sqrt(max(disc, 0.0))) / (2.0 * a2)
        return min(max(c, 0.0), 1.0)

    @property
    def max_thrust_n(self) -> float:
        return self.thrust_n(1.0)

    def hover_thrust_norm(self, g: float = 9.80665) -> float:
        """Normalized thrust that balances weight: u_z(c) = m g."""
        w = self.mass_kg * g
        if w > self.max_thrust_n:
            raise ValueError(f"vehicle {self.name}: weight {w:.1f} N exceeds max thrust {self.max_thrust_n:.1f} N")
        return self.thrust_norm_for(w)


def load_vehicle(name_or_path: str | Path) -> VehicleParams:
    path = resolve(name_or_path, "vehicles")
    if not path.exists():
        raise ConfigError(str(name_or_path), "", "no such vehicle file in config/vehicles")
    return load_config(path, VehicleParams)


def scaled_vehicle(params: VehicleParams, mass: float = 1.0, drag: float = 1.0, attitude_tau: float = 1.0) -> VehicleParams:
    """The airframe as really built, against its file (scenario ``vehicle_scale``, issue 12).

    ``mass`` scales the mass and the inertia together (same shape, heavier); ``drag`` every
    translational and rotational drag coefficient; ``attitude_tau`` the attitude loop's time
    constant 1 / ``att_p`` (the rate loop inside it is left alone: a slower or faster autopilot
    tune, not a different airframe).  Scales of 1 return ``params`` itself.
    """
    if mass == 1.0 and drag == 1.0 and attitude_tau == 1.0:
        return params
    if mass <= 0 or drag < 0 or attitude_tau <= 0:
        raise ValueError(f"vehicle scale must be positive: mass {mass}, drag {drag}, attitude_tau {attitude_tau}")
    att = dataclasses.replace(params.attitude, att_p_rp=params.attitude.att_p_rp / attitude_tau,
                              att_p_yaw=params.attitude.att_p_yaw / attitude_tau)
    return dataclasses.replace(
        params,
        mass_kg=params.mass_kg * mass,
        inertia_kgm2=tuple(j * mass for j in params.inertia_kgm2),  # type: ignore[arg-type]
        drag_trans=tuple(c * drag for c in params.drag_trans),  # type: ignore[arg-type]
        drag_rot=tuple(c * drag for c in params.drag_rot),  # type: ignore[arg-type]
        drag_linear=tuple(c * drag for c in params.drag_linear),  # type: ignore[arg-type]
        attitude=att,
    )


def mix(uz: float, mx: float, my: float, mz: float, arm: float, tau: float, f_max: float) -> tuple[float, float, float, float]:
    """Rotor thrusts for a collective thrust and body torques: the inverse of (2.8), (2.11).

    On saturation roll/pitch win over collective, and yaw gets what headroom is
    left (as PX4's mixer prioritises), so a saturated vehicle stays upright.
    """
    # max() / min() written out as the builtins evaluate them (keep the first extreme, replace
    # on strictly greater / smaller), so the result is the same float, sign of zero included:
    # the mixer runs at the attitude rate and the builtin calls were a third of its cost
    a = mx / arm  # f4 - f2
    b = my / arm  # f1 - f3
    c = mz / tau if tau > 0 else 0.0  # (f1 + f3) - (f2 + f4)
    q = 0.25 * uz
    # roll/pitch only
    f1 = q + 0.5 * b
    f3 = q - 0.5 * b
    f4 = q + 0.5 * a
    f2 = q - 0.5 * a
    hi = f1
    if f2 > hi:
        hi = f2
    if f3 > hi:
        hi = f3
    if f4 > hi:
        hi = f4
    lo = f1
    if f2 < lo:
        lo = f2
    if f3 < lo:
        lo = f3
    if f4 < lo:
        lo = f4
    if hi - lo > f_max:  # cannot fit even the tilt torques: scale them
        s = f_max / (hi - lo)
        a *= s
        b *= s
        f1, f3, f4, f2 = q + 0.5 * b, q - 0.5 * b, q + 0.5 * a, q - 0.5 * a
        hi = max(f1, f2, f3, f4)
        lo = min(f1, f2, f3, f4)
    shift = 0.0
    if hi > f_max:
        shift = f_max - hi
    elif lo < 0.0:
        shift = -lo
    f1 += shift
    f2 += shift
    f3 += shift
    f4 += shift
    # yaw: +y on rotors 1, 3; -y on 2, 4
    y = 0.25 * c
    if y > 0:
        m = f1  # y = min(y, f_max - max(f1, f3), min(f2, f4))
        if f3 > m:
            m = f3
        m = f_max - m
        if m < y:
            y = m
        m = f2
        if f4 < m:
            m = f4
        if m < y:
            y = m
    elif y < 0:
        m = f1  # y = max(y, -min(f1, f3), max(f2, f4) - f_max)
        if f3 < m:
            m = f3
        m = -m
        if m > y:
            y = m
        m = f2
        if f4 > m:
            m = f4
        m = m - f_max
        if m > y:
            y = m
    f1 += y
    f3 += y
    f2 -= y
    f4 -= y
    # each rotor min(max(f, 0), f_max)
    if 0.0 > f1:
        f1 = 0.0
    if f_max < f1:
        f1 = f_max
    if 0.0 > f2:
        f2 = 0.0
    if f_max < f2:
        f2 = f_max
    if 0.0 > f3:
        f3 = 0.0
    if f_max < f3:
        f3 = f_max
    if 0.0 > f4:
        f4 = 0.0
    if f_max < f4:
        f4 = f_max
    return (f1, f2, f3, f4)


class RigidBody:
    """State and one integration step of (2.5)-(2.16) with first-order motors.

    State (plain floats, ENU / FLU): position ``p``, velocity ``v``, attitude
    quaternion ``q`` (w, x, y, z; rotates body Q into E), body rates ``w``,
    rotor thrusts ``f``.  ``a`` is the last computed inertial acceleration and
    ``sf_q`` the specific force in body axes (what the accelerometer feels, 2.19).
    """

    __slots__ = (
        "params", "g", "p", "v", "q", "w", "f", "a", "sf_q",
        "_m", "_jx", "_jy", "_jz", "_arm", "_tau", "_mut", "_mur", "_mul", "_motor_tau",
    )

    def __init__(self, params: VehicleParams, g: float) -> None:
        self.params = params
        self.g = g
        self.p = [0.0, 0.0, 0.0]
        self.v = [0.0, 0.0, 0.0]
        self.q = [1.0, 0.0, 0.0, 0.0]
        self.w = [0.0, 0.0, 0.0]
        self.f = [0.0, 0.0, 0.0, 0.0]
        self.a = [0.0, 0.0, 0.0]
        self.sf_q = [0.0, 0.0, g]
        self._m = params.mass_kg
        self._jx, self._jy, self._jz = params.inertia_kgm2
        self._arm = params.arm_m
        self._tau = params.torque_ratio_m
        self._mut = params.drag_trans
        self._mur = params.drag_rot
        self._mul = params.drag_linear
        self._motor_tau = params.motor_tau_s

    def motor_alpha(self, h: float) -> float:
        """Exact discretisation of the first-order motor lag over one step."""
        return 1.0 - math.exp(-h / self._motor_tau)

    def step(
        self,
        h: float,
        alpha_m: float,
        fc: tuple[float, float, float, float] | list[float],
        wind_e: tuple[float, float, float] | list[float],
        dfx: float = 0.0, dfy: float = 0.0, dfz: float = 0.0,
        dmx: float = 0.0, dmy: float = 0.0, dmz: float = 0.0,
    ) -> None:
        """Advance by ``h`` seconds with rotor thrust commands ``fc`` and wind ``wind_e``."""
        f = self.f
        f1 = f[0] + (fc[0] - f[0]) * alpha_m
        f2 = f[1] + (fc[1] - f[1]) * alpha_m
        f3 = f[2] + (fc[2] - f[2]) * alpha_m
        f4 = f[3] + (fc[3] - f[3]) * alpha_m
        f[0], f[1], f[2], f[3] = f1, f2, f3, f4
        uz = f1 + f2 + f3 + f4  # (2.8)
        arm = self._arm
        mx = arm * (f4 - f2)  # (2.11)
        my = arm * (f1 - f3)
        mz = self._tau * (f1 - f2 + f3 - f4)

        qw, qx, qy, qz = self.q
        # R_e_q from the unit quaternion
        xx, yy, zz = qx * qx, qy * qy, qz * qz
        xy, xz, yz = qx * qy, qx * qz, qy * qz
        wx, wy, wz = qw * qx, qw * qy, qw * qz
        r00 = 1.0 - 2.0 * (yy + zz); r01 = 2.0 * (xy - wz); r02 = 2.0 * (xz + wy)
        r10 = 2.0 * (xy + wz); r11 = 1.0 - 2.0 * (xx + zz); r12 = 2.0 * (yz - wx)
        r20 = 2.0 * (xz - wy); r21 = 2.0 * (yz + wx); r22 = 1.0 - 2.0 * (xx + yy)

        v = self.v
        # air-relative velocity (2.13): v_w - dP_E, in body axes
        ae = wind_e[0] - v[0]
        an = wind_e[1] - v[1]
        au = wind_e[2] - v[2]
        bx = r00 * ae + r10 * an + r20 * au
        by = r01 * ae + r11 * an + r21 * au
        bz = r02 * ae + r12 * an + r22 * au
        mut0, mut1, mut2 = self._mut
        mul0, mul1, mul2 = self._mul
        dx = (mut0 * abs(bx) + mul0) * bx
        dy = (mut1 * abs(by) + mul1) * by
        dz = (mut2 * abs(bz) + mul2) * bz + uz  # thrust is along body z (2.9)
        m = self._m
        # specific force in body axes (thrust + drag + disturbance), for the IMU (2.19)
        fxe = r00 * dx + r01 * dy + r02 * dz + dfx
        fye = r10 * dx + r11 * dy + r12 * dz + dfy
        fze = r20 * dx + r21 * dy + r22 * dz + dfz
        ax = fxe / m
        ay = fye / m
        az = fze / m - self.g  # (2.15)
        sf = self.sf_q
        sf[0] = (r00 * fxe + r10 * fye + r20 * fze) / m
        sf[1] = (r01 * fxe + r11 * fye + r21 * fze) / m
        sf[2] = (r02 * fxe + r12 * fye + r22 * fze) / m
        a = self.a
        a[0], a[1], a[2] = ax, ay, az

        p = self.p
        p[0] += h * (v[0] + 0.5 * h * ax)
        p[1] += h * (v[1] + 0.5 * h * ay)
        p[2] += h * (v[2] + 0.5 * h * az)
        v[0] += h * ax
        v[1] += h * ay
        v[2] += h * az

        # rotation (2.16): J dw = M_t - sgn(w) mu^r w^2 + D_Q - w x J w
        w = self.w
        p_, q_, r_ = w
        mur0, mur1, mur2 = self._mur
        jx, jy, jz = self._jx, self._jy, self._jz
        # explicit midpoint (RK2): the gyroscopic term makes Euler gain energy in a tumble
        ux, uy, uz_ = mx + dmx, my + dmy, mz + dmz
        hh = 0.5 * h
        pm = p_ + hh * (ux - mur0 * p_ * abs(p_) - (jz - jy) * q_ * r_) / jx
        qm = q_ + hh * (uy - mur1 * q_ * abs(q_) - (jx - jz) * r_ * p_) / jy
        rm = r_ + hh * (uz_ - mur2 * r_ * abs(r_) - (jy - jx) * p_ * q_) / jz
        p1 = p_ + h * (ux - mur0 * pm * abs(pm) - (jz - jy) * qm * rm) / jx
        q1 = q_ + h * (uy - mur1 * qm * abs(qm) - (jx - jz) * rm * pm) / jy
        r1 = r_ + h * (uz_ - mur2 * rm * abs(rm) - (jy - jx) * pm * qm) / jz
        w[0], w[1], w[2] = p1, q1, r1
        # attitude: q <- q (x) exp(0.5 h w_mid), exact for constant rate over the step
        ox = 0.5 * (p_ + p1)
        oy = 0.5 * (q_ + q1)
        oz = 0.5 * (r_ + r1)
        n = _sqrt(ox * ox + oy * oy + oz * oz)
        half = 0.5 * h * n
        if n > 1e-12:
            s = _sin(half) / n
            cw, cx, cy, cz = _cos(half), ox * s, oy * s, oz * s
        else:
            cw, cx, cy, cz = 1.0, 0.5 * h * ox, 0.5 * h * oy, 0.5 * h * oz
        nw = qw * cw - qx * cx - qy * cy - qz * cz
        nx = qw * cx + qx * cw + qy * cz - qz * cy
        ny = qw * cy - qx * cz + qy * cw + qz * cx
        nz = qw * cz + qx * cy - qy * cx + qz * cw
        inv = 1.0 / _sqrt(nw * nw + nx * nx + ny * ny + nz * nz)
        qq = self.q
        qq[0], qq[1], qq[2], qq[3] = nw * inv, nx * inv, ny * inv, nz * inv


def quat_to_matrix(q: list[float] | tuple[float, ...]) -> list[list[float]]:
    """R (3x3 nested lists) of a unit quaternion (w, x, y, z)."""
    qw, qx, qy, qz = q
    xx, yy, zz = qx * qx, qy * qy, qz * qz
    xy, xz, yz = qx * qy, qx * qz, qy * qz
    wx, wy, wz = qw * qx, qw * qy, qw * qz
    return [
        [1.0 - 2.0 * (yy + zz), 2.0 * (xy - wz), 2.0 * (xz + wy)],
        [2.0 * (xy + wz), 1.0 - 2.0 * (xx + zz), 2.0 * (yz - wx)],
        [2.0 * (xz - wy), 2.0 * (yz + wx), 1.0 - 2.0 * (xx + yy)],
    ]


def quat_yaw(q: list[float] | tuple[float, ...]) -> float:
    """ENU yaw (ZYX Euler) of a quaternion (w, x, y, z)."""
    qw, qx, qy, qz = q
    return math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


def quat_mul(a: tuple[float, ...] | list[float], b: tuple[float, ...] | list[float]) -> tuple[float, float, float, float]:
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )
