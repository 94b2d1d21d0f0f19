#!/usr/bin/env python
"""Speed of the lockstep simulator: a 60 s simulated hover with all sensors, on one core.

Rows:
* ``world + alt hold``: the World alone (physics 500 Hz, attitude controller
  250 Hz, IMU 250 Hz, mag/baro 50 Hz, sonar 20 Hz, GPS and target GPS 10 Hz,
  Dryden wind) flown by a tiny baro/velocity altitude hold built here from the
  sensor readings;
* ``autopilot hold (px4)``: the same World flown by ``sitl.autopilot``'s own
  hold mode on its own navigation estimate (when that package is importable).

The last line is ``speedup: N.Nx`` for the autopilot row when it ran (the
configuration campaigns use), else for the world row: simulated seconds per
CPU second of this (single-threaded) process, i.e. the speed on one core even
when other jobs share the machine.  Wall-clock speed-up is shown beside it.
Each row is the best of ``--repeat`` runs.

    python scripts/bench_sitl.py [--scenario thesis] [--seconds 60] [--repeat 3] [--seed 1]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402

from config.loader import ConfigError, exit_on_config_error  # noqa: E402
from sitl.scenario import load_scenario  # noqa: E402
from sitl.sensors import BaroReading, ImuReading  # noqa: E402
from sitl.world import World  # noqa: E402


def run_world(scenario_name: str, seconds: float, seed: int) -> dict:
    """World + a simple altitude hold on baro and integrated vertical acceleration (no truth)."""
    sc = load_scenario(scenario_name)
    w = World(sc, seed)
    dt = 0.02
    z_sp = w.truth().p_e_m[2] if not w.on_ground else 5.0
    R_level = Rotation.from_euler("z", sc.start.yaw_deg, degrees=True)
    z_est, vz_est = None, 0.0
    n_read = 0
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(int(round(seconds / dt))):
        if z_est is None:
            thrust = w.hover_thrust_norm
        else:
            thrust = w.hover_thrust_norm * (1.0 + 0.15 * (z_sp - z_est) - 0.25 * vz_est)
        w.command_attitude(R_level, min(max(thrust, 0.0), 1.0))
        readings = w.step(dt)
        n_read += len(readings)
        for r in readings:
            if isinstance(r, BaroReading):
                z_est = r.alt_m if z_est is None else z_est + 0.05 * (r.alt_m - z_est)
            elif isinstance(r, ImuReading):
                # crude vertical acceleration (level flight): specific force z minus g, leaky
                vz_est = 0.995 * vz_est + (float(r.accel_q_mps2[2]) - sc.gravity_mps2) / sc.sensors.imu.rate_hz
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    tr = w.truth()
    return {"wall_s": wall, "cpu_s": cpu, "readings": n_read, "z_err_m": float(tr.p_e_m[2] - z_sp), "sim_s": w.t_s,
            "xy_drift_m": float(np.hypot(*(tr.p_e_m[:2] - np.array(sc.start.p_e_m[:2]))))}


def run_autopilot(scenario_name: str, seconds: float, seed: int) -> dict | None:
    try:
        from sitl.autopilot.core import Autopilot
    except Exception as err:  # the other sitl engineer's package may not exist yet
        print(f"(autopilot row skipped: {type(err).__name__}: {err})", file=sys.stderr)
        return None
    sc = load_scenario(scenario_name)
    w = World(sc, seed)
    ap = Autopilot(w, "px4")
    z0 = w.truth().p_e_m[2]
    xy0 = w.truth().p_e_m[:2].copy()
    n_read = 0
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(int(round(seconds / 0.02))):
        n_read += len(ap.step(0.02))
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    tr = w.truth()
    return {"wall_s": wall, "cpu_s": cpu, "readings": n_read, "z_err_m": float(tr.p_e_m[2] - z0), "sim_s": w.t_s,
            "xy_drift_m": float(np.hypot(*(tr.p_e_m[:2] - xy0)))}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="thesis", help="scenario name or path (default thesis: wind + gusts)")
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args(argv)
    try:
        sc = load_scenario(a.scenario)
    except ConfigError as err:
        exit_on_config_error(err)
    if sc.start.mode != "airborne":
        print(f"note: scenario {sc.name} starts on the ground; the world row climbs to 5 m", file=sys.stderr)

    rows = []
    for label, fn in (("world + alt hold", run_world), ("autopilot hold (px4)", run_autopilot)):
        best = None
        for _ in range(max(1, a.repeat)):
            r = fn(a.scenario, a.seconds, a.seed)
            if r is None:
                break
            if best is None or r["cpu_s"] < best["cpu_s"]:
                best = r
        if best is not None:
            rows.append((label, best))

    print(f"bench_sitl: scenario {sc.name}, {a.seconds:g} s simulated, physics {sc.physics_rate_hz:g} Hz, "
          f"attitude {sc.attitude_rate_hz:g} Hz, IMU {sc.sensors.imu.rate_hz:g} Hz, best of {a.repeat}, one core")
    print(f"{'driver':<22} {'sim s':>6} {'cpu s':>7} {'wall s':>7} {'x (cpu)':>8} {'x (wall)':>8} {'us/step':>8} "
          f"{'readings':>9} {'z err m':>8} {'xy drift m':>10}")
    for label, r in rows:
        steps = r["sim_s"] * sc.physics_rate_hz
        print(f"{label:<22} {r['sim_s']:>6.1f} {r['cpu_s']:>7.3f} {r['wall_s']:>7.3f} {r['sim_s'] / r['cpu_s']:>7.1f}x "
              f"{r['sim_s'] / r['wall_s']:>7.1f}x {1e6 * r['cpu_s'] / steps:>8.1f} {r['readings']:>9d} "
              f"{r['z_err_m']:>8.3f} {r['xy_drift_m']:>10.2f}")
    print("(world + alt hold has no position hold: it drifts with the wind, as it should)")
    head = rows[-1][1]
    print(f"speedup: {head['sim_s'] / head['cpu_s']:.1f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
