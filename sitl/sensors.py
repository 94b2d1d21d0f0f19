"""Sensor readings and the thesis sensor models (2.19)-(2.25), each seeded and at its own rate.

Readings (frozen dataclasses, ENU / FLU, SI, stamped with simulated time ``t_s``):

    ImuReading(t_s, accel_q_mps2, gyro_q_radps)   # (2.19), (2.20)-(2.21)
    MagReading(t_s, yaw_enu_rad)                  # (2.22)
    GpsReading(t_s, p_e_m, v_e_mps)               # (2.23), local ENU about the scenario origin
    BaroReading(t_s, alt_m, pressure_pa, temperature_c)   # (2.24)
    RangeReading(t_s, distance_m | None)          # (2.25) + dropouts / false short readings
    TargetGpsReading(t_s, p_e_m, v_e_mps)         # the target vehicle's own GPS (2.23)

Bias model: every bias is the decaying random walk of (2.21),
db/dt = -b / tau + eps, discretised exactly (an Ornstein-Uhlenbeck process).
It is parameterised by its stationary standard deviation ``sigma`` and ``tau``
(the driving noise then has intensity 2 sigma^2 / tau) and starts from its
stationary distribution, so "bias_sigma" is what a user sees over many runs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Union

import numpy as np
from scipy import signal

from sitl.scenario import BaroConfig, GpsConfig, GpsGlitch, ImuConfig, MagConfig, RangeConfig, TargetGpsConfig


@dataclass(frozen=True, eq=False, slots=True)
class ImuReading:
    t_s: float
    accel_q_mps2: np.ndarray  # (3,) specific force, ~[0, 0, +g] at rest
    gyro_q_radps: np.ndarray  # (3,)


@dataclass(frozen=True, slots=True)
class MagReading:
    t_s: float
    yaw_enu_rad: float


@dataclass(frozen=True, eq=False, slots=True)
class GpsReading:
    t_s: float
    p_e_m: np.ndarray  # (3,) local ENU about (origin_lat_deg, origin_lon_deg, origin_alt_m)
    v_e_mps: np.ndarray  # (3,)


@dataclass(frozen=True, slots=True)
class BaroReading:
    t_s: float
    alt_m: float  # above the origin (home), biased
    pressure_pa: float
    temperature_c: float


@dataclass(frozen=True, slots=True)
class RangeReading:
    t_s: float
    distance_m: float | None  # None = no echo (beyond range or dropped ping)


@dataclass(frozen=True, eq=False, slots=True)
class TargetGpsReading:
    t_s: float
    p_e_m: np.ndarray  # (3,)
    v_e_mps: np.ndarray  # (3,)


SensorReading = Union[ImuReading, MagReading, GpsReading, BaroReading, RangeReading, TargetGpsReading]


class OUBias:
    """Decaying random-walk bias (2.21), exact discretisation, stationary start."""

    __slots__ = ("a", "q", "b", "rng")

    def __init__(self, sigma: np.ndarray | float, tau_s: float, dt_s: float, rng: np.random.Generator) -> None:
        sigma = np.atleast_1d(np.asarray(sigma, dtype=float))
        self.a = math.exp(-dt_s / tau_s)
        self.q = sigma * math.sqrt(1.0 - self.a * self.a)
        self.rng = rng
        self.b = sigma * rng.standard_normal(sigma.shape)

    def step(self) -> np.ndarray:
        self.b = self.a * self.b + self.q * self.rng.standard_normal(self.b.shape)
        return self.b

    def step1(self) -> float:
        """:meth:`step` for a single bias, in floats: the same draw (a scalar ``standard_normal``
        is the same stream as a one-element one) and the same arithmetic, without the array
        temporaries.  Returns the new bias; ``b`` is updated in place."""
        b = self.a * float(self.b[0]) + float(self.q[0]) * self.rng.standard_normal()
        self.b[0] = b
        return b


class Imu:
    """Accelerometer (2.19): specific force + white noise (bias calibrated out, as the thesis says,
    unless the scenario leaves a constant ``accel_bias_mps2``); gyroscope (2.20): rates + white noise
    + decaying random-walk bias (2.21).  Both in the IMU's axes: the body's unless ``mount_error_deg``.

    Noise and bias are drawn in vectorised blocks (the IMU is the fastest sensor);
    the sequence depends only on the seed, not on how the world is stepped.
    """

    BLOCK = 512

    def __init__(self, cfg: ImuConfig, rng: np.random.Generator) -> None:
        self.cfg = cfg
        self.rng = rng
        self.period_s = 1.0 / cfg.rate_hz
        self.gyro_bias = OUBias(np.full(3, cfg.gyro_bias_sigma_radps), cfg.gyro_bias_tau_s, self.period_s, rng)
        self._buf: list[list[float]] = []
        self._i = 0
        # Issue 12 mismatch (ImuConfig): a constant accelerometer bias and the IMU rotated from the
        # body axes.  Readings are in the IMU's axes, v_i = R_q_i^T v_q; identity / zero by default,
        # and then skipped so the default readings stay bit-identical.
        self._accel_bias = tuple(float(b) for b in cfg.accel_bias_mps2)
        r, p, y = (math.radians(a) for a in cfg.mount_error_deg)
        if r == 0.0 and p == 0.0 and y == 0.0:
            self._R_i_q: tuple[tuple[float, float, float], ...] | None = None
        else:
            from scipy.spatial.transform import Rotation

            R_q_i = Rotation.from_euler("ZYX", [y, p, r]).as_matrix()
            self._R_i_q = tuple(tuple(float(v) for v in row) for row in R_q_i.T)

    def _rot(self, v: list[float]) -> list[float]:
        m = self._R_i_q
        if m is None:
            return v
        return [m[0][0] * v[0] + m[0][1] * v[1] + m[0][2] * v[2],
                m[1][0] * v[0] + m[1][1] * v[1] + m[1][2] * v[2],
                m[2][0] * v[0] + m[2][1] * v[1] + m[2][2] * v[2]]

    def _refill(self) -> None:
        c = self.cfg
        n = self.BLOCK
        white = self.rng.standard_normal((n, 9))
        ob = self.gyro_bias
        # (2.21) exactly discretised, a block at a time: b_k = a b_{k-1} + q w_k
        drive = white[:, 6:9] * ob.q
        zi = (ob.a * ob.b)[None, :]
        bias = signal.lfilter([1.0], [1.0, -ob.a], drive, axis=0, zi=zi)[0]
        ob.b = bias[-1].copy()
        out = np.empty((n, 6))
        out[:, :3] = c.accel_noise_mps2 * white[:, :3]
        out[:, 3:] = c.gyro_noise_radps * white[:, 3:6] + bias
        self._buf = out.tolist()
        self._bias_blk = bias
        self._i = 0

    @property
    def bias_now(self) -> np.ndarray:
        """Gyro bias (2.21) in the last reading (the truth a filter's bias estimate should find)."""
        if self._i == 0:
            return self.gyro_bias.b.copy() if not self._buf else self._bias_blk[0].copy()
        return self._bias_blk[self._i - 1].copy()

    def sample(self, t_s: float, sf_q: list[float], w_q: list[float]) -> ImuReading:
        if self._i >= len(self._buf):
            self._refill()
        e = self._buf[self._i]
        self._i += 1
        if self._R_i_q is not None:
            sf_q, w_q = self._rot(sf_q), self._rot(w_q)
        ba = self._accel_bias
        if ba[0] or ba[1] or ba[2]:
            e = [e[0] + ba[0], e[1] + ba[1], e[2] + ba[2], e[3], e[4], e[5]]
        acc = np.array((sf_q[0] + e[0], sf_q[1] + e[1], sf_q[2] + e[2]))
        gyr = np.array((w_q[0] + e[3], w_q[1] + e[4], w_q[2] + e[5]))
        return ImuReading(t_s, acc, gyr)


class Magnetometer:
    """Yaw from the magnetometer (2.22): yaw + noise + slowly varying bias."""

    def __init__(self, cfg: MagConfig, rng: np.random.Generator) -> None:
        self.cfg = cfg
        self.rng = rng
        self.period_s = 1.0 / cfg.rate_hz
        self.bias = OUBias(cfg.bias_sigma_rad, cfg.bias_tau_s, self.period_s, rng)

    @property
    def bias_now(self) -> float:
        return float(self.bias.b[0])

    def sample(self, t_s: float, yaw_rad: float) -> MagReading:
        b = self.bias.step1()
        y = yaw_rad + b + self.cfg.noise_rad * float(self.rng.standard_normal())
        return MagReading(t_s, math.remainder(y, 2.0 * math.pi))


class Gps:
    """GPS position (2.23): truth + white noise + random-walk bias (to ~5 m); velocity + white noise.

    Used for the vehicle (with an optional glitch: a step in position) and for the target.
    """

    def __init__(self, cfg: GpsConfig | TargetGpsConfig, rng: np.random.Generator, glitch: GpsGlitch | None = None) -> None:
        self.cfg = cfg
        self.rng = rng
        self.glitch = glitch
        self.period_s = 1.0 / cfg.rate_hz
        self.bias = OUBias(np.array(cfg.bias_sigma_m, dtype=float), cfg.bias_tau_s, self.period_s, rng)

    @property
    def bias_now(self) -> np.ndarray:
        """Position bias (2.23) of the last reading (without a glitch offset)."""
        return self.bias.b.copy()

    def _measure(self, t_s: float, p_e_m: np.ndarray, v_e_mps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        n = self.rng.standard_normal(6)
        p = p_e_m + self.bias.step() + self.cfg.noise_m * n[:3]
        v = v_e_mps + self.cfg.vel_noise_mps * n[3:]
        g = self.glitch
        if g is not None and t_s >= g.t_s and (g.duration_s is None or t_s < g.t_s + g.duration_s):
            p = p + np.asarray(g.offset_e_m)
        return p, v

    def sample(self, t_s: float, p_e_m: np.ndarray, v_e_mps: np.ndarray) -> GpsReading:
        return GpsReading(t_s, *self._measure(t_s, p_e_m, v_e_mps))

    def sample_target(self, t_s: float, p_e_m: np.ndarray, v_e_mps: np.ndarray) -> TargetGpsReading:
        return TargetGpsReading(t_s, *self._measure(t_s, p_e_m, v_e_mps))


def isa_pressure_pa(alt_amsl_m: float) -> float:
    """ISA troposphere pressure at an altitude above mean sea level."""
    return 101325.0 * (1.0 - 2.25577e-5 * alt_amsl_m) ** 5.25588


def isa_temperature_c(alt_amsl_m: float) -> float:
    return 15.0 - 0.0065 * alt_amsl_m


class Barometer:
    """Barometric altitude (2.24): height + noise + drifting bias; pressure from ISA at the biased altitude."""

    def __init__(self, cfg: BaroConfig, origin_alt_m: float, rng: np.random.Generator) -> None:
        self.cfg = cfg
        self.rng = rng
        self.origin_alt_m = origin_alt_m
        self.period_s = 1.0 / cfg.rate_hz
        self.bias = OUBias(cfg.bias_sigma_m, cfg.bias_tau_s, self.period_s, rng)

    @property
    def bias_now(self) -> float:
        return float(self.bias.b[0])

    def sample(self, t_s: float, z_e_m: float, airspeed_mps: float = 0.0) -> BaroReading:
        """``airspeed_mps`` adds the static-port error: the dynamic pressure of the relative
        wind reads as altitude, -k v^2 / (2 g) (the gust sensitivity the thesis notes for 2.24)."""
        alt = z_e_m + self.bias.step1() + self.cfg.noise_m * float(self.rng.standard_normal())
        k = self.cfg.airspeed_error_coeff
        if k:
            alt -= k * airspeed_mps * airspeed_mps / (2.0 * 9.80665)
        amsl = self.origin_alt_m + alt
        return BaroReading(t_s, alt, isa_pressure_pa(amsl), isa_temperature_c(amsl))


class Rangefinder:
    """Downward sonar (2.25): unbiased distance + noise, with missed pings and false short readings.

    ``sample`` takes the true distance along body -z to the first surface (or
    None when the ray meets nothing within range, e.g. inverted).
    """

    def __init__(self, cfg: RangeConfig, rng: np.random.Generator) -> None:
        self.cfg = cfg
        self.rng = rng
        self.period_s = 1.0 / cfg.rate_hz

    def sample(self, t_s: float, true_distance_m: float | None) -> RangeReading:
        c = self.cfg
        u = self.rng.random(3)  # always draw the same count: keeps the stream aligned
        n = float(self.rng.standard_normal())
        if true_distance_m is None or true_distance_m > c.max_m:
            return RangeReading(t_s, None)
        if u[0] < c.dropout_prob:
            return RangeReading(t_s, None)
        if u[1] < c.false_short_prob:
            # an echo from downwash / noise: shorter than the truth, anywhere down to min
            d = c.min_m + u[2] * max(true_distance_m - c.min_m, 0.0)
            return RangeReading(t_s, d)
        d = true_distance_m + c.noise_m * n
        return RangeReading(t_s, min(max(d, c.min_m), c.max_m))
