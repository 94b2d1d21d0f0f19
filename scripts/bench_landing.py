#!/usr/bin/env python3
"""Speed of whole lockstep landings (harness.fly.fly), in ONE process, on one core.

For each vision mode and seed it flies one landing and prints a row: simulated
seconds, CPU seconds (``time.process_time()`` of this single-threaded process,
so the figure holds even when other jobs share the machine) and the real-time
factor per CPU second (sim s / CPU s).  With the per-part breakdown (on by
default; ``--no-breakdown`` flies untimed) each row also shows the CPU seconds
spent in each part of the loop:

* ``world+autopilot``: sitl World (500 Hz physics, sensors, wind, target) + Autopilot;
* ``lander``: guidance.Lander (estimators, controllers), including the camera's
  attitude / prediction queries to it;
* ``camera capture``: rendering a frame (rendered) or the truth snapshot (synthetic);
* ``camera process``: AprilTag detection + pose (rendered) or the 2.27 noise model;
* ``recorder``: the harness's truth/estimate log for scoring;
* ``harness loop``: the rest (the loop itself, building measurement samples, scoring).

The timers cost roughly 1-2 % of the CPU time; the total and the factor include them.
The first landing of a process also pays one-off imports and caches; ``--warmup``
flies an extra untimed landing first.

The last line is ONE JSON object: ``realtime_factor_synthetic`` / ``realtime_factor_rendered``
(total sim s / total CPU s over the seeds of that mode, for the modes flown), per-mode
CPU totals per part, and the rows.

    python scripts/bench_landing.py                                # thesis, seeds 1-3, synthetic + rendered
    python scripts/bench_landing.py --vision synthetic --seeds 1-5 --lander lander_tuned
    python scripts/bench_landing.py --scenario stationary --vision rendered --no-breakdown
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from harness.campaign import DEFAULT_LANDER, parse_seeds  # noqa: E402
from config.loader import ConfigError, exit_on_config_error  # noqa: E402

PARTS = ("world+autopilot", "lander", "camera capture", "camera process", "recorder", "harness loop")


def fly_one(scenario: str, seed: int, vision: str, lander: str, control_hz: float, breakdown: bool) -> dict:
    from harness.fly import fly
    from guidance.params import load_lander_config

    cfg = load_lander_config(lander) if lander else None
    parts: dict[str, float] | None = {} if breakdown else None
    c0 = time.process_time()
    res = fly(scenario, seed, vision=vision, lander_cfg=cfg, control_hz=control_hz, _part_cpu_s=parts)
    cpu = time.process_time() - c0
    return {"scenario": scenario, "vision": vision, "seed": seed, "outcome": res.outcome,
            "touchdown_error_m": res.touchdown_error_m, "sim_s": res.sim_time_s, "cpu_s": cpu,
            "realtime_factor": res.sim_time_s / cpu if cpu > 0 else float("nan"), "parts_cpu_s": parts or {}}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], epilog=__doc__.split("\n\n", 1)[1],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="thesis", help="scenario name in config/scenarios (default thesis)")
    ap.add_argument("--seeds", default="1-3", help="seeds, e.g. 1-3 or 1,4,7 (default 1-3)")
    ap.add_argument("--vision", choices=("synthetic", "rendered", "both"), default="both",
                    help="camera model: synthetic (thesis 2.27), rendered (sitl.camera + vision.PadTracker) or both")
    ap.add_argument("--lander", default=DEFAULT_LANDER,
                    help=f"lander config name or path (default {DEFAULT_LANDER}, as campaigns fly)")
    ap.add_argument("--control-hz", type=float, default=50.0, help="control rate, Hz (default 50, as scripts/fly.py)")
    ap.add_argument("--no-breakdown", action="store_true", help="fly untimed: no per-part CPU columns")
    ap.add_argument("--warmup", action="store_true", help="fly one untimed landing first (imports, caches)")
    ap.add_argument("--default-gc", action="store_true",
                    help="keep Python's default garbage-collector threshold (by default this process tunes it "
                         "as campaign workers do: harness.campaign.tune_gc_for_batch)")
    a = ap.parse_args(argv)
    if not a.default_gc:
        from harness.campaign import tune_gc_for_batch

        tune_gc_for_batch()
    try:
        seeds = parse_seeds(a.seeds)
    except ValueError as err:
        ap.error(str(err))
    modes = ("synthetic", "rendered") if a.vision == "both" else (a.vision,)
    if "rendered" in modes:
        from harness.fly import vision_available

        if not vision_available():
            print("rendered vision is not available (vision.PadTracker missing)", file=sys.stderr)
            return 2
    if a.warmup:
        fly_one(a.scenario, seeds[0], modes[0], a.lander, a.control_hz, False)

    breakdown = not a.no_breakdown
    hdr = f"{'scenario':<12} {'vision':<9} {'seed':>4} {'outcome':<15} {'sim s':>6} {'CPU s':>6} {'x RT/CPU':>8}"
    if breakdown:
        hdr += "".join(f" {p:>15}" for p in PARTS)
    print(hdr)
    rows: list[dict] = []
    summary: dict[str, object] = {"scenario": a.scenario, "seeds": seeds, "lander": a.lander,
                                  "control_hz": a.control_hz, "breakdown_timers": breakdown,
                                  "batch_gc": not a.default_gc}
    for mode in modes:
        mode_rows = []
        for seed in seeds:
            r = fly_one(a.scenario, seed, mode, a.lander, a.control_hz, breakdown)
            mode_rows.append(r)
            line = (f"{r['scenario']:<12} {mode:<9} {seed:>4} {r['outcome']:<15} {r['sim_s']:>6.1f} "
                    f"{r['cpu_s']:>6.2f} {r['realtime_factor']:>8.1f}")
            if breakdown:
                line += "".join(f" {r['parts_cpu_s'].get(p, 0.0):>15.3f}" for p in PARTS)
            print(line, flush=True)
        sim = sum(r["sim_s"] for r in mode_rows)
        cpu = sum(r["cpu_s"] for r in mode_rows)
        line = f"{'total':<12} {mode:<9} {'':>4} {'':<15} {sim:>6.1f} {cpu:>6.2f} {sim / cpu:>8.1f}"
        if breakdown:
            tot = {p: sum(r["parts_cpu_s"].get(p, 0.0) for r in mode_rows) for p in PARTS}
            line += "".join(f" {tot[p]:>15.3f}" for p in PARTS)
            summary[f"parts_cpu_s_{mode}"] = {p: round(v, 4) for p, v in tot.items()}
        print(line)
        summary[f"realtime_factor_{mode}"] = round(sim / cpu, 3)
        summary[f"cpu_s_{mode}"] = round(cpu, 3)
        summary[f"sim_s_{mode}"] = round(sim, 3)
        rows.extend(mode_rows)
    summary["rows"] = [{k: (round(v, 4) if isinstance(v, float) else v) for k, v in r.items() if k != "parts_cpu_s"}
                       for r in rows]
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except ConfigError as err:
        exit_on_config_error(err)
