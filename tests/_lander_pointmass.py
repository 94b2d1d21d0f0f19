"""A tiny point-mass quadrotor (first-order attitude & thrust, drag 2.13, wind) for Lander unit tests.

Test helper only: it lets the Lander fly closed-loop without the sitl World,
so the core's logic is tested on its own.  Sensors are ideal except GPS bias,
3 cm vision noise (2.27) and a capture-to-delivery delay.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from estimation.measurements import (AttitudeSample, ImuSample, PadObservation, Phase, TargetGpsSample,
                                     VehicleNavSample)
from guidance.lander import Lander

G = 9.80665


@dataclass
class PointMassWorld:
    seed: int = 0
    p: np.ndarray = field(default_factory=lambda: np.array([-60.0, -40.0, 10.0]))
    v: np.ndarray = field(default_factory=lambda: np.zeros(3))
    yaw: float = 0.3
    pt: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 0.3]))
    vt: np.ndarray = field(default_factory=lambda: np.array([1.5, 0.5, 0.0]))
    wind: np.ndarray = field(default_factory=lambda: np.array([3.0, -4.0, 0.2]))
    vision_noise_m: float = 0.03
    vision_delay_s: float = 0.04
    fov_half_deg: float = 30.0
    camera_ok: bool = True
    hover: float = 0.45
    mass: float = 1.6
    mu: np.ndarray = field(default_factory=lambda: np.array([0.1, 0.1, 0.15]))

    def __post_init__(self) -> None:
        self.rng = np.random.default_rng(self.seed)
        self.gps_bias = np.r_[self.rng.normal(0, 2, 2), 0.0]
        self.tgt_bias = np.r_[self.rng.normal(0, 2, 2), 0.0]
        self.roll = self.pitch = 0.0
        self.thrust = self.hover
        self.t = 0.0
        self._pending: list[tuple[float, PadObservation]] = []

    def R(self) -> Rotation:
        return Rotation.from_euler("ZYX", [self.yaw, self.pitch, self.roll])

    def fly(self, lander: Lander, t_end: float, start_at: float | None = 0.5, control_hz: float = 50.0,
            dt: float = 0.002, stop_on=(Phase.LANDED, Phase.IDLE), abort_at: float | None = None):
        k = 0
        n_ctrl = max(1, int(round(1.0 / (control_hz * dt))))
        started = False
        sp = None
        log = []
        while self.t < t_end:
            t = self.t
            if k % 10 == 0:
                lander.on_attitude(AttitudeSample(t, self.R(), np.zeros(3)))
                lander.on_nav(VehicleNavSample(t, self.p + self.gps_bias, self.v.copy()))
            if k % 50 == 0:
                lander.on_target_gps(TargetGpsSample(t, self.pt + self.tgt_bias, self.vt.copy()))
            if k % 4 == 0:
                f = self.thrust * G / self.hover
                va = self.wind - self.v
                drag = np.sign(va) * self.mu * va * va
                lander.on_imu(ImuSample(t, np.array([0, 0, f]) + self.R().inv().apply(drag / self.mass), np.zeros(3)))
            if k % 25 == 0 and self.camera_ok:
                self._capture(t)
            while self._pending and self._pending[0][0] <= t:
                lander.on_frame_detections(self._pending.pop(0)[1])
            if k % n_ctrl == 0:
                if start_at is not None and not started and t >= start_at:
                    started, _ = lander.start(t)
                if abort_at is not None and t >= abort_at and lander.phase not in (Phase.ABORT, Phase.IDLE):
                    lander.abort(t, "test abort")
                    abort_at = None
                sp = lander.step(t)
                log.append((t, sp.phase, *(self.pt - self.p)))
                if started and sp.phase in stop_on:
                    break
            self._dynamics(sp, dt)
            if self.p[2] <= self.pt[2] and self.t > 1.0:
                break  # contact with the deck (or ground level)
            k += 1
        return log

    def _capture(self, t: float) -> None:
        rel_e = self.pt - self.p
        body = self.R().inv().apply(rel_e)
        if body[2] >= -0.3:
            return
        ang = math.atan2(math.hypot(body[0], body[1]), -body[2])
        if ang > math.radians(self.fov_half_deg):
            return
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        rq0 = np.array([c * rel_e[0] + s * rel_e[1], -s * rel_e[0] + c * rel_e[1], rel_e[2]])
        z = rq0 + self.rng.normal(0, self.vision_noise_m, 3)
        obs = PadObservation(t, z, np.eye(3) * self.vision_noise_m**2, Rotation.identity())
        self._pending.append((t + self.vision_delay_s, obs))

    def _dynamics(self, sp, dt: float) -> None:
        if sp is not None and sp.active:
            a = dt / 0.08
            self.roll += (sp.roll_rad - self.roll) * a
            self.pitch += (sp.pitch_rad - self.pitch) * a
            self.thrust += (sp.thrust_norm - self.thrust) * dt / 0.03
        elif sp is not None:  # handed back: the autopilot levels and hovers
            self.roll *= 1 - dt / 0.1
            self.pitch *= 1 - dt / 0.1
            self.thrust = self.hover - 0.5 * self.v[2] * self.hover / G
        f = self.R().apply([0, 0, self.thrust * G / self.hover * self.mass])
        va = self.wind - self.v
        acc = (f + np.sign(va) * self.mu * va * va) / self.mass - [0, 0, G]
        self.v = self.v + acc * dt
        self.p = self.p + self.v * dt
        self.pt = self.pt + self.vt * dt
        self.t += dt
