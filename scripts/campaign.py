#!/usr/bin/env python3
"""Fly N seeds x a grid of scenarios in lockstep and write tables + a report (issue 6).

    python scripts/campaign.py --scenarios all --seeds 1-50 --out docs/campaign
    python scripts/campaign.py --scenarios thesis,ship --seeds 1-10 --out /tmp/c --workers 2
    python scripts/campaign.py ... --scheduler tcp://10.0.0.5:8786      # on a Dask cluster
    python scripts/campaign.py --out docs/campaign --report-only         # redraw from runs.jsonl
    python scripts/campaign.py --scenarios stationary,thesis --modes pilot,px4_precland,ardupilot_plnd \
        --seeds 1-10 --out docs/campaign/modes                               # autopilot-led side by side

Writes ``<out>/runs.jsonl`` (append-only, makes the campaign resumable: finished
runs are never flown again), ``runs.json``/``runs.csv``, ``summary.json``/``summary.csv``,
``report.md`` and PNG figures.  Prints the per-scenario table and the wall time.

With ``--modes`` (issue 15) every scenario is flown in each mode (``pilot``: precland flies;
``px4_precland`` / ``ardupilot_plnd``: precland is the sensor of the autopilot's own precision
landing; the flavour follows the mode) and ``<out>/summary.json`` is a list of rows with
``scenario, mode, runs, success_rate, touchdown_error_p50_m, touchdown_error_p95_m`` (+ more),
``<out>/summary.md`` the scenario x mode table.  Without ``--modes`` nothing changes.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from harness.campaign import (  # noqa: E402
    DEFAULT_LANDER,
    ResultStore,
    expand,
    parse_seeds,
    resolve_scenarios,
    run_campaign,
    summarise,
    write_tables,
)
from harness.report import write_report  # noqa: E402


def _table(summary: list[dict]) -> str:
    def f(x, nd=3):
        return "-" if x is None else f"{x:.{nd}f}"

    lines = [f"{'scenario':<24} {'runs':>4} {'success':>8} {'td p50':>7} {'td p95':>7} {'trk x':>7} {'trk y':>7}"]
    for s in summary:
        lines.append(
            f"{s['scenario']:<24} {s['runs']:>4} {100 * s['success_rate']:>7.0f}% {f(s['touchdown_error_p50_m']):>7} "
            f"{f(s['touchdown_error_p95_m']):>7} {f(s['rms_tracking_x_m']):>7} {f(s['rms_tracking_y_m']):>7}"
        )
    return "\n".join(lines)


def _code_versions(rows: list[dict], out: Path) -> str:
    """Commits the rows were flown with (recorded per run), else what campaign_meta.json says."""
    vs = sorted({str(r["code_version"]) for r in rows if r.get("code_version")})
    if vs:
        return ", ".join(vs)
    meta = out / "campaign_meta.json"
    if meta.exists():
        try:
            return str(json.loads(meta.read_text()).get("code_version", ""))
        except (OSError, ValueError):
            return ""
    return ""


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenarios", default="all", help="'all' (the issue-6 grid) or a comma list of names/paths")
    ap.add_argument("--seeds", default="1-50", help="e.g. 1-50 or 1,3,5-7")
    ap.add_argument("--out", default="docs/campaign", help="output directory")
    ap.add_argument("--workers", type=int, default=None, help="local processes (default: all cores)")
    ap.add_argument("--scheduler", default=None, help="Dask scheduler address, e.g. tcp://HOST:PORT")
    ap.add_argument("--vision", default="rendered", choices=("synthetic", "rendered", "auto"),
                    help="rendered (default): sitl's camera renderer + the AprilTag tracker, the chain a vehicle "
                         "flies; synthetic: the thesis's measurement model (2.27), about 2x faster")
    ap.add_argument("--control-hz", default="50", help="control rate in Hz, or 'thesis' (10/20 Hz)")
    ap.add_argument("--flavour", default="px4", choices=("px4", "ardupilot"))
    ap.add_argument("--lander", default=DEFAULT_LANDER,
                    help=f"landing-core config, a name under config/ or a path (default {DEFAULT_LANDER}: the 50 Hz "
                         "gains the daemon presets fly; 'lander' = thesis Table 4.1)")
    ap.add_argument("--max-sim-s", type=float, default=None, help="cap each flight's simulated time")
    ap.add_argument("--plot-seeds", default="1", help="seeds whose flights are plotted into <out>/plots ('' = none)")
    ap.add_argument("--vehicle-model", default="config", choices=["config", "exact"],
                    help="config (default): each landing flies the lander config's vehicle model, as a user writes it; "
                         "exact: the simulated airframe's own mass, drag and thrust map (the thesis replication)")
    ap.add_argument("--report-only", action="store_true", help="no flying: rebuild tables and report from runs.jsonl")
    ap.add_argument("--nice", type=int, default=10,
                    help="raise the niceness of this process and its local workers (batch work must not starve "
                         "real-time processes on the same machine); 0 = unchanged")
    ap.add_argument("--no-progress", action="store_true")
    ap.add_argument("--modes", default=None,
                    help="comma list of pilot, px4_precland, ardupilot_plnd: fly each scenario in each mode (issue 15)")
    a = ap.parse_args(argv)

    if a.nice > 0:
        try:
            os.nice(a.nice)
        except OSError:
            pass
    out = Path(a.out)
    command = "python scripts/campaign.py " + " ".join(shlex.quote(x) for x in (argv if argv is not None else sys.argv[1:]))
    try:
        scenarios = resolve_scenarios(a.scenarios)
        seeds = parse_seeds(a.seeds)
        plot_seeds = tuple(parse_seeds(a.plot_seeds)) if a.plot_seeds.strip() else ()
        control_hz: float | str = "thesis" if a.control_hz == "thesis" else float(a.control_hz)
    except ValueError as err:
        print(f"campaign: {err}", file=sys.stderr)
        return 2
    try:
        from config.loader import ConfigError
        from guidance.params import load_lander_config

        load_lander_config(a.lander)  # a broken or missing config fails here, not in every run
    except (ConfigError, OSError, ValueError) as err:
        print(f"campaign: --lander {a.lander}: {err}", file=sys.stderr)
        return 2
    vision = a.vision
    if vision == "auto":
        from harness.fly import vision_available

        vision = "rendered" if vision_available() else "synthetic"
    if a.modes is not None:
        return _modes_campaign(a, out, command, scenarios, seeds, vision, control_hz)
    specs = expand(scenarios, seeds, seed_major=True, vision=vision, control_hz=control_hz, flavour=a.flavour,
                   max_sim_s=a.max_sim_s, lander=a.lander, vehicle_model=a.vehicle_model)

    t0 = time.perf_counter()
    if a.report_only:
        store = ResultStore(out / "runs.jsonl")
        rows = [store.rows[s.key] for s in specs if s.key in store]
        where = "report only"
    else:
        import functools

        from harness.campaign import run_one

        runner = functools.partial(run_one, plot_dir=str(out / "plots"), plot_seeds=plot_seeds)
        if a.scheduler:
            where = f"Dask scheduler {a.scheduler}"
        else:
            where = f"{a.workers or os.cpu_count()} local processes"
        rows = run_campaign(specs, out, workers=a.workers, scheduler=a.scheduler, progress=not a.no_progress,
                            runner=runner)
    elapsed = time.perf_counter() - t0
    rows = [r for r in rows if r.get("outcome") != "error"] + [r for r in rows if r.get("outcome") == "error"]
    summary = summarise(sorted(rows, key=lambda r: scenarios.index(r["scenario"]) if r.get("scenario") in scenarios else 0))
    write_tables(rows, summary, out)
    write_report(rows, summary, out, command=command, elapsed_s=None if a.report_only else elapsed, workers=where,
                 code_version=_code_versions(rows, out))
    print(_table(summary))
    flown = sum(1 for r in rows)
    if a.report_only:
        print(f"{flown} landings (report only: nothing flown); report {out / 'report.md'}")
    else:
        print(f"{flown} landings; campaign wall time {elapsed:.1f} s on {where}; report {out / 'report.md'}")
    print(json.dumps({"runs": flown, "scenarios": len(summary), "wall_time_s": round(elapsed, 1)}))
    return 0


def _modes_campaign(a: argparse.Namespace, out: Path, command: str, scenarios: list[str], seeds: list[int],
                    vision: str, control_hz: float | str) -> int:
    """--modes: the scenario x mode grid; summary.json rows per (scenario, mode)."""
    import functools

    from harness.autopilot_led import FLAVOUR_OF_MODE, MODES
    from harness.campaign import ResultStore, modes_table_md, run_one, summarise_modes, write_modes_tables

    modes = [m.strip() for m in a.modes.split(",") if m.strip()]
    bad = [m for m in modes if m not in MODES]
    if not modes or bad:
        print(f"campaign: --modes {a.modes!r}: expected a comma list of {', '.join(MODES)}", file=sys.stderr)
        return 2
    per_mode = [expand(scenarios, seeds, seed_major=True, vision=vision, control_hz=control_hz,
                       flavour=FLAVOUR_OF_MODE.get(m, a.flavour), max_sim_s=a.max_sim_s, lander=a.lander, mode=m,
                       vehicle_model=a.vehicle_model)
                for m in modes]
    specs = [s for group in zip(*per_mode) for s in group]  # interleaved: a campaign stopped early covers every cell
    t0 = time.perf_counter()
    if a.report_only:
        store = ResultStore(out / "runs.jsonl")
        rows = [store.rows[s.key] for s in specs if s.key in store]
    else:
        runner = functools.partial(run_one, plot_dir=str(out / "plots"), plot_seeds=())
        rows = run_campaign(specs, out, workers=a.workers, scheduler=a.scheduler, progress=not a.no_progress,
                            runner=runner)
    elapsed = time.perf_counter() - t0
    for r in rows:
        r.setdefault("mode", "pilot")
    summary = summarise_modes([r for r in rows if r.get("outcome") != "error"], scenarios, modes)
    table = modes_table_md(summary, scenarios, modes)
    errors = sum(1 for r in rows if r.get("outcome") == "error")
    meta = (f"{command}\n\n{len(rows)} landings ({errors} errors), vision {vision}, seeds {seeds[0]}-{seeds[-1]}; "
            f"cell: success (touchdown error p50 / p95 over the runs that touched down)")
    write_modes_tables(rows, summary, out, table + "\n\n" + meta)
    print(table)
    print(f"{len(rows)} landings ({errors} errors); wall time {elapsed:.1f} s")
    print(json.dumps({"runs": len(rows), "cells": len(summary), "wall_time_s": round(elapsed, 1)}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
