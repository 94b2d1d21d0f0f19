#!/usr/bin/env python3
"""Cost of the estimation filters per call, and the delayed-fusion benefit, printed as tables.

    python scripts/bench_estimation.py [--n 20000]

Table 1: microseconds per call (one core; the process CPU time is used, so a
busy machine inflates it less than wall time would).
Table 2: relative-estimator position / velocity error on a synthetic 5 m/s
crossing target seen at 20 Hz with 3 cm noise and a camera latency, fused
(a) at capture time by replay (precland) and (b) as if current (naive):
what delayed fusion buys.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from estimation.height import HeightEstimator  # noqa: E402
from estimation.inertial import TargetCvFilter  # noqa: E402
from estimation.measurements import BaroSample, PadObservation, RangeSample, TargetGpsSample  # noqa: E402
from estimation.relative import RelativeEstimator, RelativeEstimatorConfig, relative_step  # noqa: E402


def _cpu_us(fn, n: int) -> float:
    t0 = time.process_time()
    for _ in range(n):
        fn()
    return (time.process_time() - t0) / n * 1e6


def table_costs(n: int) -> list[tuple[str, float]]:
    cfg = RelativeEstimatorConfig()
    x, P = np.zeros(9), np.eye(9)
    rows = [("relative_step (9 states, cached model)", _cpu_us(lambda: relative_step(x, P, 0.008, np.ones(3), 0.1, cfg), n))]

    est = RelativeEstimator(cfg)
    est.propagate(0.0, np.zeros(3), 0.0)
    est.on_observation(PadObservation(0.0, np.array([0, 0, -5.0]), np.eye(3) * 1e-3, Rotation.identity()))
    state = {"t": 0.0}

    def imu():
        state["t"] += 0.008
        est.propagate(state["t"], np.zeros(3), 0.0)

    rows.append(("RelativeEstimator.propagate (IMU 125 Hz)", _cpu_us(imu, n)))
    rng = np.random.default_rng(0)

    def late_obs():
        for _ in range(6):  # 48 ms of IMU, then a frame captured 50 ms ago
            imu()
        est.on_observation(PadObservation(state["t"] - 0.05, np.array([0, 0, -5.0]) + rng.normal(size=3) * 0.03,
                                          np.eye(3) * 9e-4, Rotation.identity()))

    per = _cpu_us(late_obs, max(1, n // 10))
    rows.append(("6 IMU steps + late frame (50 ms replay)", per))

    h = HeightEstimator()
    h.initialise(0.0, 5.0)
    hs = {"t": 0.0}

    def height():
        hs["t"] += 0.02
        h.propagate(hs["t"], 0.0)
        h.on_range(RangeSample(hs["t"], 5.0))
        h.on_baro(BaroSample(hs["t"], 5.5))

    rows.append(("HeightEstimator propagate + sonar + baro", _cpu_us(height, n // 2)))
    tf = TargetCvFilter()
    ts = {"t": 0.0}

    def gps():
        ts["t"] += 0.1
        tf.on_gps(TargetGpsSample(ts["t"], np.array([ts["t"], 0.0, 0.0]), np.array([1.0, 0, 0])))

    rows.append(("TargetCvFilter.on_gps", _cpu_us(gps, n // 2)))
    return rows


def table_latency() -> list[tuple[float, float, float, float, float]]:
    out = []
    cfg = RelativeEstimatorConfig(estimate_accel_bias=False, history_s=0.5)
    v = np.array([5.0, 0.0, 0.0])
    p0 = np.array([0.0, 0.0, -5.0])
    for lag_s in (0.0, 0.05, 0.15, 0.2):
        errs = {"replay": ([], []), "naive": ([], [])}
        rng = np.random.default_rng(1)
        good, naive = RelativeEstimator(cfg), RelativeEstimator(cfg)
        dt = 0.005
        lag = int(round(lag_s / dt))
        for k in range(2000):
            t = k * dt
            for e in (good, naive):
                e.propagate(t, np.zeros(3), 0.0)
            if k % 10 == 0 and k >= lag:
                tc = t - lag * dt
                z = p0 + v * tc + rng.normal(size=3) * 0.03
                good.on_observation(PadObservation(tc, z, np.eye(3) * 9e-4, Rotation.identity()), v)
                naive.on_observation(PadObservation(t, z, np.eye(3) * 9e-4, Rotation.identity()), v)
            if k > 400:
                for name, e in (("replay", good), ("naive", naive)):
                    errs[name][0].append(np.linalg.norm(e.state.p_rel_q0_m[:2] - (p0 + v * t)[:2]))
                    errs[name][1].append(np.linalg.norm(e.state.v_rel_q0_mps[:2] - v[:2]))
        rms = lambda a: float(np.sqrt(np.mean(np.square(a))))  # noqa: E731
        out.append((lag_s, rms(errs["replay"][0]), rms(errs["naive"][0]), rms(errs["replay"][1]), rms(errs["naive"][1])))
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=20000)
    a = ap.parse_args()
    print(f"{'call':<44} {'us/call':>9}")
    for name, us in table_costs(a.n):
        print(f"{name:<44} {us:>9.1f}")
    print()
    print(f"{'latency s':>9} {'pos RMS replay':>15} {'pos RMS naive':>14} {'vel RMS replay':>15} {'vel RMS naive':>14}")
    for lag, pr, pn, vr, vn in table_latency():
        print(f"{lag:>9.3f} {pr:>15.3f} {pn:>14.3f} {vr:>15.3f} {vn:>14.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
