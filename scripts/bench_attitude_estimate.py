#!/usr/bin/env python3
"""How wrong is the sitl autopilot's attitude estimate (what ATTITUDE_QUATERNION reports) in lockstep landings?

    python scripts/bench_attitude_estimate.py [--scenario thesis] [--seeds 1,2] [--vision synthetic]
                                              [--flavour px4] [--lander NAME]

Flies ``harness.fly.fly`` and, every autopilot step, compares the
autopilot's estimate (``Autopilot.nav_est.q``, i.e. ``ap.nav.R_e_q``) with the
World's true attitude. Prints, per seed and Lander phase, the tilt error (angle
between the estimated and true E-up axis seen in body axes, i.e. the roll / pitch
error that the level-frame (Q0) compensation of (2.26) sees; yaw-free) p50 / p95
/ max, the yaw error RMS (which carries the magnetometer bias (2.22) by design),
the true tilt p95 (how hard the vehicle manoeuvred), and "z_E": the angle between
estimated and true body z axes in E, which also contains yaw error x sin(tilt) --
with a 10 deg yaw bias at 25 deg of tilt that alone is ~4 deg, though roll and
pitch are right.
Truth is read here only for scoring; the estimator never sees it.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

import harness.fly as lockstep
from guidance.params import load_lander_config
from sitl.autopilot import Autopilot


def _up(q) -> tuple[float, float, float]:
    """Body z axis in E (third column of R_e_q) for a w, x, y, z quaternion."""
    w, x, y, z = q
    return (2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y))


def _grav_q(q) -> tuple[float, float, float]:
    """E up axis in body axes (third row of R_e_q): the accelerometer's 'down' -- yaw-free."""
    w, x, y, z = q
    return (2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y))


def _angle(a, b) -> float:
    return math.degrees(math.acos(max(-1.0, min(1.0, a[0] * b[0] + a[1] * b[1] + a[2] * b[2]))))


def _yaw(q) -> float:
    w, x, y, z = q
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


class _RecordingAutopilot(Autopilot):
    """Autopilot that logs (t, tilt error, yaw error, true tilt, body-z error in E) after every step (scoring only)."""

    log: list[tuple[float, float, float, float, float]]

    def step(self, dt_s: float):
        out = super().step(dt_s)
        if not hasattr(self, "log"):
            self.log = []
        est = self.nav_est
        if est.attitude_valid and self.world.touchdown is None:  # contact tips the airframe: not estimation
            qt = tuple(float(v) for v in self.world.body.q)
            ut = _up(qt)
            dyaw = math.remainder(_yaw(est.q) - _yaw(qt), 2.0 * math.pi)
            self.log.append((self.t_s, _angle(_grav_q(est.q), _grav_q(qt)), math.degrees(dyaw),
                             math.degrees(math.acos(max(-1.0, min(1.0, ut[2])))),
                             _angle(_up(est.q), ut)))
        _LAST[0] = self
        return out


_LAST: list = [None]


def _phase_at(transitions, t: np.ndarray) -> np.ndarray:
    ph = np.full(t.shape, "IDLE", dtype=object)
    for (tt, _frm, to, *_rest) in transitions:
        ph[t >= tt] = to
    return ph


def fly_one(scenario: str, seed: int, vision: str, flavour: str, lander: str | None):
    lockstep.Autopilot = _RecordingAutopilot  # the harness builds its autopilot by this name
    cfg = load_lander_config(lander) if lander else None
    t0 = time.perf_counter()
    res = lockstep.fly(scenario, seed, vision=vision, flavour=flavour, lander_cfg=cfg)
    wall = time.perf_counter() - t0
    ap = _LAST[0]
    a = np.array(ap.log, dtype=float)
    return res, a, wall


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default="thesis")
    p.add_argument("--seeds", default="1,2", help="e.g. 1,2 or 1-4")
    p.add_argument("--vision", default="synthetic", choices=("synthetic", "rendered"))
    p.add_argument("--flavour", default="px4", choices=("px4", "ardupilot"))
    p.add_argument("--lander", default="lander_tuned", help="lander config name/path ('' = default)")
    a = p.parse_args()
    seeds: list[int] = []
    for part in a.seeds.split(","):
        lo, _, hi = part.partition("-")
        seeds += list(range(int(lo), int(hi or lo) + 1))
    print(f"scenario={a.scenario} vision={a.vision} flavour={a.flavour} lander={a.lander or 'default'}")
    hdr = (f"{'seed':>4} {'phase':<12}{'n':>7}{'tilt p50':>9}{'p95':>7}{'max':>7}{'yaw rms':>8}{'true tilt p95':>14}"
           f"{'z_E p50':>8}{'p95':>7}")
    print(hdr)
    allrows = []
    for s in seeds:
        res, d, wall = fly_one(a.scenario, s, a.vision, a.flavour, a.lander)
        ph = _phase_at(res.phases, d[:, 0])
        for name in ("RENDEZVOUS", "ACQUISITION", "TRACKING", "DESCENT", "FINAL", "ALL"):
            m = np.ones(len(d), bool) if name == "ALL" else (ph == name)
            if not m.any():
                continue
            x = d[m]
            print(f"{s:>4} {name:<12}{m.sum():>7}{np.percentile(x[:, 1], 50):>9.2f}{np.percentile(x[:, 1], 95):>7.2f}"
                  f"{x[:, 1].max():>7.2f}{math.sqrt(np.mean(x[:, 2] ** 2)):>8.2f}{np.percentile(x[:, 3], 95):>14.2f}"
                  f"{np.percentile(x[:, 4], 50):>8.2f}{np.percentile(x[:, 4], 95):>7.2f}")
        allrows.append((d, ph))
        ho = math.degrees(getattr(_LAST[0].nav_est, "heading_offset_rad", float("nan")))
        print(f"     -> {res.outcome} touchdown_error={res.touchdown_error_m:.3f} m, wall {wall:.0f} s, "
              f"observer heading offset {ho:.1f} deg (end)")
    d = np.concatenate([r[0] for r in allrows])
    ph = np.concatenate([r[1] for r in allrows])
    m = ph == "TRACKING"
    if m.any():
        x = d[m, 1]
        print(f"ALL seeds TRACKING tilt error deg: p50 {np.percentile(x, 50):.2f} p95 {np.percentile(x, 95):.2f} "
              f"max {x.max():.2f}")
    x = d[:, 1]
    print(f"ALL seeds ALL phases tilt error deg: p50 {np.percentile(x, 50):.2f} p95 {np.percentile(x, 95):.2f} max {x.max():.2f}")


if __name__ == "__main__":
    main()
