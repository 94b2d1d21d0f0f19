#!/usr/bin/env python3
"""How much the simulated autopilot (and its MAVLink face) costs on top of the World, in lockstep.

    python scripts/bench_autopilot.py [--scenario thesis] [--seconds 60] [--seed 0]

Prints a table of speed-up over real time for: the World alone (stepped at the
control rate with a fixed command), World + Autopilot (estimator, hold mode), and
World + Autopilot + MavlinkFace (all default streams encoded on two links).
"""

from __future__ import annotations

import argparse
import time

from sitl.autopilot import Autopilot
from sitl.mavlink_face import MavlinkFace
from sitl.scenario import load_scenario
from sitl.world import World


def run(kind: str, scenario: str, seconds: float, seed: int) -> float:
    w = World(load_scenario(scenario), seed)
    dt = 0.01
    n = int(round(seconds / dt))
    if kind == "world":
        w.command_attitude_q((1.0, 0.0, 0.0, 0.0), w.hover_thrust_norm)
        t0 = time.perf_counter()
        for _ in range(n):
            w.step(dt)
        return time.perf_counter() - t0
    ap = Autopilot(w, "px4")
    face = MavlinkFace(ap) if kind == "face" else None
    t0 = time.perf_counter()
    for _ in range(n):
        ap.step(dt)
        if face is not None:
            face.tick()
            face.poll()
    return time.perf_counter() - t0


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default="thesis")
    p.add_argument("--seconds", type=float, default=60.0)
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args()
    print(f"scenario={a.scenario} simulated={a.seconds:g} s, step 10 ms, one process")
    print(f"{'what':<28}{'wall s':>9}{'speed-up':>10}")
    for kind, label in (("world", "World"), ("autopilot", "World + Autopilot"),
                        ("face", "World + Autopilot + MAVLink")):
        wall = run(kind, a.scenario, a.seconds, a.seed)
        print(f"{label:<28}{wall:>9.2f}{a.seconds / wall:>9.1f}x")


if __name__ == "__main__":
    main()
