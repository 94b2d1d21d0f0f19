"""A tiny stand-in for sitl.world.World, for the autopilot's sans-IO tests.

Point mass + first-order attitude tracking, linear thrust map, ground at z = 0,
sensors at fixed rates with constant, known biases (so tests can check that
the autopilot's estimate carries them).  Same interface as the real World.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from sitl.scenario import Scenario, StartConfig
from sitl.sensors import BaroReading, GpsReading, ImuReading, MagReading, RangeReading, TargetGpsReading

G = 9.80665


@dataclass(frozen=True, eq=False)
class FakeTruth:
    t_s: float
    p_e_m: np.ndarray
    v_e_mps: np.ndarray
    R_e_q: Rotation
    on_ground: bool


@dataclass
class FakeWorld:
    airborne: bool = False
    alt_m: float = 10.0
    yaw_deg: float = 90.0
    mag_bias_rad: float = 0.0
    gps_bias_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    baro_bias_m: float = 0.0
    wind_accel: tuple[float, float, float] = (0.0, 0.0, 0.0)  # constant disturbance acceleration
    att_tau_s: float = 0.08
    seed: int = 0
    hover_thrust_norm: float = 0.5
    t_s: float = 0.0
    touchdown: object = None
    commands: list = field(default_factory=list)

    def __post_init__(self) -> None:
        start = StartConfig(mode="airborne" if self.airborne else "ground",
                            p_e_m=(0.0, 0.0, self.alt_m if self.airborne else 0.0), yaw_deg=self.yaw_deg)
        self.scenario = Scenario(name="fake", start=start)
        self.rng = np.random.default_rng(self.seed)
        self.p = np.array(start.p_e_m, dtype=float)
        self.v = np.zeros(3)
        self.R = Rotation.from_euler("z", math.radians(self.yaw_deg))
        self.R_sp = self.R
        self.thrust = self.hover_thrust_norm if self.airborne else 0.0
        self.motors = self.airborne
        self.yaw_rate = None
        self.omega = np.zeros(3)
        self._n = 0  # 1 kHz ticks
        self.on_ground = not self.airborne

    def command_attitude(self, R_e_q_target, thrust_norm, yaw_rate_radps=None):
        self.R_sp = R_e_q_target
        self.thrust = float(thrust_norm)
        self.yaw_rate = yaw_rate_radps
        self.motors = True

    def command_motors_off(self):
        self.motors = False
        self.thrust = 0.0

    def truth(self) -> FakeTruth:
        return FakeTruth(self.t_s, self.p.copy(), self.v.copy(), self.R, self.on_ground)

    def step(self, dt_s: float):
        out = []
        n = max(1, int(round(dt_s * 1000)))
        h = dt_s / n
        for _ in range(n):
            if self.yaw_rate is not None:
                self.R_sp = Rotation.from_euler("z", self.yaw_rate * h) * self.R_sp
            err = (self.R.inv() * self.R_sp).as_rotvec()
            self.omega = err / self.att_tau_s
            self.R = self.R * Rotation.from_rotvec(self.omega * h)
            f_thrust = (self.thrust / self.hover_thrust_norm) * G if self.motors else 0.0
            a = self.R.apply([0.0, 0.0, f_thrust]) + np.array(self.wind_accel) - 0.1 * self.v
            a[2] -= G
            self.v = self.v + a * h
            self.p = self.p + self.v * h
            if self.p[2] <= 0.0:
                self.p[2] = 0.0
                if self.v[2] < 0:
                    self.v[:] = 0.0
                self.on_ground = True
                a = np.zeros(3)
            else:
                self.on_ground = False
            self._n += 1
            self.t_s = self._n * 1e-3
            t = self.t_s
            f_body = self.R.inv().apply(a + np.array([0.0, 0.0, G]))
            if self._n % 4 == 0:
                out.append(ImuReading(t, f_body + self.rng.normal(0, 0.02, 3), self.omega + self.rng.normal(0, 0.002, 3)))
            if self._n % 20 == 0:
                yaw = self.R.as_euler("ZYX")[0] + self.mag_bias_rad
                out.append(MagReading(t, float(math.atan2(math.sin(yaw), math.cos(yaw)))))
                out.append(BaroReading(t, float(self.p[2] + self.baro_bias_m + self.rng.normal(0, 0.05)), 101000.0, 20.0))
            if self._n % 100 == 0:
                out.append(GpsReading(t, self.p + np.array(self.gps_bias_m) + self.rng.normal(0, 0.05, 3),
                                      self.v + self.rng.normal(0, 0.02, 3)))
                out.append(TargetGpsReading(t, np.array([30.0, 0.0, 0.0]), np.zeros(3)))
            if self._n % 50 == 0:
                out.append(RangeReading(t, float(self.p[2]) if self.p[2] < 7.0 else None))
        return out
