#!/usr/bin/env python3
"""Fly lockstep landings of a scenario over seeds; print thesis Table 4.2 beside ours; one JSON line last.

    python scripts/fly.py --scenario thesis --seeds 1-50 [--plot DIR] [--control-hz 50|thesis]
                          [--vision rendered|synthetic] [--flavour px4|ardupilot] [--lander NAME|PATH]
                          [--mode pilot|px4_precland|ardupilot_plnd]
                                    [--pad NAME] [--jobs N] [--verbose] --json
    python scripts/fly.py --thesis --seeds 1-50 --json      # the thesis replication

Defaults are what a vehicle flies and what scripts/campaign.py and the daemon's sitl presets use:
the rendered camera (sitl's renderer + the AprilTag tracker) and the ``lander_tuned`` gains.
``--thesis`` is the thesis replication: ``--vision synthetic --lander lander --vehicle-model exact``
(the measurement model (2.27), the thesis's Table 4.1 gains, the simulated airframe's own model);
each option can still be given on its own.  By default the Lander flies with the vehicle model its
config states (``--vehicle-model config``), as on a user's vehicle, not the simulated airframe's.

The last line of output (with --json) is ONE JSON object with at least
``runs, success_rate, touchdown_error_p50_m, touchdown_error_p95_m,
rms_tracking_x_m, rms_tracking_y_m, velocity_lag_s, vision`` (stable keys).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from config.loader import ConfigError, exit_on_config_error  # noqa: E402

DEFAULT_LANDER = "lander_tuned"  # = harness.campaign.DEFAULT_LANDER (not imported: --help stays light)


def parse_seeds(text: str) -> list[int]:
    """'1-50', '3', '1,4,7-9' -> list of ints."""
    out: list[int] = []
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        if "-" in part:
            a, b = part.split("-", 1)
            lo, hi = int(a), int(b)
            if hi < lo:
                raise ValueError(f"bad seed range {part!r}")
            out.extend(range(lo, hi + 1))
        else:
            out.append(int(part))
    if not out:
        raise ValueError("no seeds")
    return out


def _one(args: tuple) -> dict:
    scenario, seed, hz, vision, plot, flavour, lander, pad, mode, vehicle_model = args
    from harness.fly import fly
    from guidance.params import load_lander_config

    try:
        cfg = load_lander_config(lander) if lander else None
        return fly(scenario, seed, control_hz=hz, vision=vision, plot_dir=plot, flavour=flavour, lander_cfg=cfg,
                   pad=pad, mode=mode, vehicle_model=vehicle_model).to_dict()
    except Exception as err:  # noqa: BLE001 - one broken run must not lose the other 49; it is counted
        return {"seed": seed, "success": False, "outcome": "error", "reason": f"{type(err).__name__}: {err}",
                "touchdown_error_m": None, "touchdown_vh_rel_mps": None, "velocity_lag_s": None, "rms": {},
                "sim_time_s": 0.0, "wall_time_s": 0.0}


def _pct(xs: list[float], q: float) -> float:
    xs = [x for x in xs if x is not None and math.isfinite(x)]
    return float(np.percentile(xs, q)) if xs else float("nan")


def _rms_pool(results: list[dict], key: str) -> float:
    vals = [r["rms"].get(key) for r in results]
    vals = [v for v in vals if v is not None and math.isfinite(v)]
    return float(math.sqrt(np.mean(np.square(vals)))) if vals else float("nan")


def summarize(results: list[dict], vision: str) -> dict:
    n = len(results)
    ok = [r for r in results if r["success"]]
    td = [r["touchdown_error_m"] for r in results if r["touchdown_error_m"] is not None]
    lags = [r["velocity_lag_s"] for r in results if r["velocity_lag_s"] is not None]
    outcomes: dict[str, int] = {}
    for r in results:
        outcomes[r["outcome"]] = outcomes.get(r["outcome"], 0) + 1
    return {
        "runs": n,
        "success_rate": len(ok) / n if n else float("nan"),
        "touchdown_error_p50_m": _pct(td, 50),
        "touchdown_error_p95_m": _pct(td, 95),
        "touchdown_error_max_m": max(td) if td else float("nan"),
        "touchdown_vh_rel_p95_mps": _pct([r["touchdown_vh_rel_mps"] for r in results if r["touchdown_vh_rel_mps"] is not None], 95),
        "rms_tracking_x_m": _rms_pool(results, "tracking_x_m"),
        "rms_tracking_y_m": _rms_pool(results, "tracking_y_m"),
        "rms_descent_x_m": _rms_pool(results, "tracking_aligned_x_m"),
        "rms_descent_y_m": _rms_pool(results, "tracking_aligned_y_m"),
        "velocity_lag_s": float(np.median(lags)) if lags else float("nan"),
        "touchdown_descent_speed_p95_mps": _pct([max(0.0, -r["touchdown_vz_mps"]) for r in results
                                                 if r.get("touchdown_vz_mps") is not None], 95),
        "blind_time_p50_s": _pct([r.get("blind_time_s") for r in results], 50),
        "blind_time_max_s": _pct([r.get("blind_time_s") for r in results], 100),
        "tilt_cmd_band_rms_p50_deg": _pct([r.get("tilt_cmd_band_rms_deg") for r in results], 50),
        "vision": vision,
        "outcomes": outcomes,
    }


ROWS = [
    ("Rendezvous", "Along Track (m/s)", "rendezvous_along_track_mps"),
    ("", "Cross Track (m)", "rendezvous_cross_track_m"),
    ("Target Acquisition", "X-Position (m)", "acquisition_x_m"),
    ("", "Y-Position (m)", "acquisition_y_m"),
    ("Target Tracking", "X-Position (m)", "tracking_x_m"),
    ("", "Y-Position (m)", "tracking_y_m"),
    ("Quadrotor GPS", "X-Position (m)", "gps_x_m"),
    ("", "Y-Position (m)", "gps_y_m"),
    ("Magnetometer", "Yaw (deg)", "mag_yaw_deg"),
]


def print_table(results: list[dict], summary: dict) -> None:
    from harness.fly import THESIS_TABLE_4_2

    print(f"{'RMS errors (Table 4.2 layout)':<40}{'thesis':>10}{'precland':>10}")
    for stage, what, key in ROWS:
        ours = _rms_pool(results, key)
        print(f"{stage:<20}{what:<20}{THESIS_TABLE_4_2[key]:>10.4f}{ours:>10.4f}")
    print(f"{'tracking RMS after alignment X / Y (m)':<40}{'':>10}{summary['rms_descent_x_m']:>10.4f} / {summary['rms_descent_y_m']:.4f}")
    print(f"{'tracking estimate error X / Y (m)':<40}{'':>10}{_rms_pool(results, 'tracking_est_err_x_m'):>10.4f} / {_rms_pool(results, 'tracking_est_err_y_m'):.4f}")
    print(f"{'relative-velocity lag (s, median)':<40}{'~0.46':>10}{summary['velocity_lag_s']:>10.3f}")
    print(f"{'runs / success rate':<40}{'':>10}{summary['runs']:>6d} / {summary['success_rate']:.2f}")
    print(f"{'touchdown error p50 / p95 / max (m)':<40}{'':>10}{summary['touchdown_error_p50_m']:>10.3f} / "
          f"{summary['touchdown_error_p95_m']:.3f} / {summary['touchdown_error_max_m']:.3f}")
    print(f"{'touchdown descent speed p95 (m/s)':<40}{'':>10}{summary['touchdown_descent_speed_p95_mps']:>10.2f}")
    print(f"{'blind before touchdown p50 / max (s)':<40}{'':>10}{summary['blind_time_p50_s']:>10.2f} / {summary['blind_time_max_s']:.2f}")
    print(f"{'DESCENT tilt 1-5 Hz RMS p50 (deg)':<40}{'':>10}{summary['tilt_cmd_band_rms_p50_deg']:>10.2f}")
    print(f"outcomes: {summary['outcomes']}")


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """The command line, defaults resolved (``vision``, ``lander`` never None)."""
    ap = build_parser()
    a = ap.parse_args(argv)
    a.vision = a.vision or ("synthetic" if a.thesis else "rendered")
    a.lander = a.lander or ("lander" if a.thesis else DEFAULT_LANDER)
    a.vehicle_model = a.vehicle_model or ("exact" if a.thesis else "config")
    a.parser = ap
    return a


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="thesis", help="scenario name (config/scenarios) or YAML path")
    ap.add_argument("--seeds", default="1", help="e.g. 1-50 or 1,3,5")
    ap.add_argument("--plot", default=None, metavar="DIR", help="write a PNG per run into DIR")
    ap.add_argument("--control-hz", default="50", help="control rate in Hz, or 'thesis' (10 Hz inertial / 20 Hz relative)")
    ap.add_argument("--vision", default=None, choices=["rendered", "synthetic"],
                    help="rendered (default): sitl's camera renderer + the AprilTag tracker; synthetic: the thesis's "
                         "measurement model (2.27), faster")
    ap.add_argument("--flavour", default=None, choices=["px4", "ardupilot"], help="autopilot flavour (default px4; "
                    "an autopilot-led --mode sets its own)")
    ap.add_argument("--mode", default="pilot", choices=["pilot", "px4_precland", "ardupilot_plnd"],
                    help="pilot (default): precland flies the landing; px4_precland / ardupilot_plnd: precland is "
                         "only the sensor (LANDING_TARGET) and the simulated autopilot's own precision landing "
                         "flies it (docs/sensor-mode.md)")
    ap.add_argument("--lander", default=None,
                    help=f"lander config name (config/) or path (default {DEFAULT_LANDER}: the gains the daemon presets "
                         "fly; 'lander' = the thesis's Table 4.1)")
    ap.add_argument("--thesis", action="store_true",
                    help="the thesis replication: --vision synthetic --lander lander --vehicle-model exact (unless given)")
    ap.add_argument("--vehicle-model", default=None, choices=["config", "exact"],
                    help="config (default): the Lander flies with its config's vehicle model, as a user writes it; "
                         "exact: the simulated airframe's own mass, drag and thrust map (the thesis replication)")
    ap.add_argument("--pad", default=None, help="override the scenario's pad (config/pads), e.g. single020 = the thesis's 0.20 m tag")
    ap.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1), help="parallel processes")
    ap.add_argument("--json", action="store_true", help="end with one JSON summary line")
    ap.add_argument("--verbose", action="store_true", help="one line per run")
    return ap


def main(argv: list[str] | None = None) -> int:
    a = parse_args(argv)
    ap = a.parser
    try:
        seeds = parse_seeds(a.seeds)
    except ValueError as err:
        ap.error(str(err))
    hz: float | str = a.control_hz
    if hz != "thesis":
        try:
            hz = float(hz)
        except ValueError:
            ap.error(f"--control-hz: expected a number or 'thesis', got {a.control_hz!r}")
    try:
        from guidance.params import load_lander_config
        from sitl.scenario import load_scenario

        load_scenario(a.scenario)
        load_lander_config(a.lander)
    except ConfigError as err:
        exit_on_config_error(err)
    if a.vision == "rendered":
        from harness.fly import vision_available

        if not vision_available():
            print("vision package has no PadTracker: use --vision synthetic", file=sys.stderr)
            return 2
    if a.mode != "pilot":
        from harness.autopilot_led import FLAVOUR_OF_MODE

        if a.flavour is not None and a.flavour != FLAVOUR_OF_MODE[a.mode]:
            ap.error(f"--mode {a.mode} flies the {FLAVOUR_OF_MODE[a.mode]} autopilot: drop --flavour {a.flavour}")
        a.flavour = FLAVOUR_OF_MODE[a.mode]
    a.flavour = a.flavour or "px4"
    jobs = [(a.scenario, s, hz, a.vision, a.plot, a.flavour, a.lander, a.pad, a.mode, a.vehicle_model) for s in seeds]
    results: list[dict] = []
    if a.jobs > 1 and len(jobs) > 1:
        with ProcessPoolExecutor(max_workers=a.jobs) as ex:
            for r in ex.map(_one, jobs):
                results.append(r)
                if a.verbose:
                    _line(r)
    else:
        for j in jobs:
            r = _one(j)
            results.append(r)
            if a.verbose:
                _line(r)
    summary = summarize(results, a.vision)
    print(f"scenario {a.scenario}, mode {a.mode}, vehicle model {a.vehicle_model}, pad {a.pad or 'scenario default'}, flavour {a.flavour}, control {hz} Hz, "
          f"vision {a.vision}, lander {a.lander}{' (thesis Table 4.1)' if a.lander == 'lander' else ''}, seeds {a.seeds}")
    print_table(results, summary)
    if a.json:
        print(json.dumps({k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in summary.items()}))
    return 0


def _f(x: float | None) -> str:
    return "  nan" if x is None else f"{x:.3f}"


def _line(r: dict) -> None:
    e = r["touchdown_error_m"]
    print(f"seed {r['seed']:>3}: {r['outcome']:<15} err {e if e is None else round(e, 3)!s:>6}  "
          f"track RMS {_f(r['rms']['tracking_x_m'])}/{_f(r['rms']['tracking_y_m'])}  lag {_f(r['velocity_lag_s'])}  "
          f"t {r['sim_time_s']:.0f}s wall {r['wall_time_s']:.1f}s  {r['reason']}", flush=True)


if __name__ == "__main__":
    sys.exit(main())
