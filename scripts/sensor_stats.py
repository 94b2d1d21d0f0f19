#!/usr/bin/env python
"""Simulated sensor errors over seeded runs, beside the thesis's Table 4.2 where it has a number.

Flies the World of a scenario (default ``thesis``) level at hover thrust (it
drifts with the wind; the truth is known either way) for ``--seconds`` per
seed and compares every reading with the truth at its timestamp.

    python scripts/sensor_stats.py [--scenario thesis] [--seeds 1-40] [--seconds 60]
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from config.loader import ConfigError, exit_on_config_error  # noqa: E402
from sitl.scenario import load_scenario  # noqa: E402
from sitl.sensors import BaroReading, GpsReading, ImuReading, MagReading, RangeReading, TargetGpsReading  # noqa: E402
from sitl.vehicle import quat_yaw  # noqa: E402
from sitl.world import World  # noqa: E402

THESIS = {"gps_x_m": 2.4769, "gps_y_m": 2.0442, "mag_yaw_deg": 6.8675}  # Table 4.2


def seeds_arg(text: str) -> list[int]:
    out: list[int] = []
    for part in text.split(","):
        a, _, b = part.partition("-")
        out.extend(range(int(a), int(b or a) + 1))
    return out


def run(scenario_name: str, seed: int, seconds: float) -> dict[str, list[float]]:
    sc = load_scenario(scenario_name)
    w = World(sc, seed)
    yaw0 = math.radians(sc.start.yaw_deg)
    q_level = (math.cos(0.5 * yaw0), 0.0, 0.0, math.sin(0.5 * yaw0))
    e: dict[str, list[float]] = {k: [] for k in ("gps_x", "gps_y", "gps_z", "tgps_x", "tgps_y", "mag", "baro",
                                                 "gyro", "acc", "range_err", "range_none", "range_short")}
    for _ in range(int(round(seconds / 0.02))):
        w.command_attitude_q(q_level, w.hover_thrust_norm)
        rs = w.step(0.02)
        tr = w.truth()  # readings of this step are compared with the truth at the step's end:
        for r in rs:  # only the ones stamped now (the slow sensors) are compared exactly
            if r.t_s != tr.t_s:
                continue
            if isinstance(r, GpsReading):
                d = r.p_e_m - tr.p_e_m
                e["gps_x"].append(d[0]); e["gps_y"].append(d[1]); e["gps_z"].append(d[2])
            elif isinstance(r, TargetGpsReading):
                d = r.p_e_m - tr.pad_p_e_m
                e["tgps_x"].append(d[0]); e["tgps_y"].append(d[1])
            elif isinstance(r, MagReading):
                e["mag"].append(math.degrees(math.remainder(r.yaw_enu_rad - quat_yaw(tr.q_e_q_wxyz), 2 * math.pi)))
            elif isinstance(r, BaroReading):
                e["baro"].append(r.alt_m - tr.p_e_m[2])
            elif isinstance(r, ImuReading):
                e["gyro"].extend((r.gyro_q_radps - tr.omega_q_radps).tolist())
                sf = tr.R_e_q.inv().apply(tr.a_e_mps2 + [0.0, 0.0, sc.gravity_mps2])
                e["acc"].extend((r.accel_q_mps2 - sf).tolist())
            elif isinstance(r, RangeReading):
                true_d = w._range_truth(tr.t_s)
                if r.distance_m is None:
                    e["range_none"].append(1.0)
                else:
                    e["range_none"].append(0.0)
                    short = true_d is not None and r.distance_m < true_d - 5 * sc.sensors.range.noise_m
                    e["range_short"].append(float(short))
                    if not short and true_d is not None:
                        e["range_err"].append(r.distance_m - true_d)
    return e


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="thesis")
    ap.add_argument("--seeds", default="1-40", type=seeds_arg)
    ap.add_argument("--seconds", type=float, default=60.0)
    a = ap.parse_args(argv)
    try:
        sc = load_scenario(a.scenario)
    except ConfigError as err:
        exit_on_config_error(err)
    tot: dict[str, list[float]] = {}
    for s in a.seeds:
        for k, v in run(a.scenario, s, a.seconds).items():
            tot.setdefault(k, []).extend(v)

    def rms(k: str) -> float:
        v = np.asarray(tot[k], dtype=float)
        return float(np.sqrt(np.mean(v**2))) if v.size else float("nan")

    def mean(k: str) -> float:
        return float(np.mean(tot[k])) if tot[k] else float("nan")

    s = sc.sensors
    rows = [
        ("GPS x error RMS (m)", rms("gps_x"), THESIS["gps_x_m"], f"bias sigma {s.gps.bias_sigma_m[0]}, noise {s.gps.noise_m}"),
        ("GPS y error RMS (m)", rms("gps_y"), THESIS["gps_y_m"], f"bias sigma {s.gps.bias_sigma_m[1]}, noise {s.gps.noise_m}"),
        ("GPS z error RMS (m)", rms("gps_z"), None, f"bias sigma {s.gps.bias_sigma_m[2]}"),
        ("GPS horiz. error p95 (m)", float(np.percentile(np.hypot(tot["gps_x"], tot["gps_y"]), 95)), None,
         "thesis: 'within about 5 m'"),
        ("target GPS x/y RMS (m)", math.hypot(rms("tgps_x"), rms("tgps_y")) / math.sqrt(2), None,
         f"bias sigma {sc.target.gps.bias_sigma_m[0]}"),
        ("magnetometer yaw RMS (deg)", rms("mag"), THESIS["mag_yaw_deg"],
         f"bias sigma {math.degrees(s.mag.bias_sigma_rad):.1f} deg"),
        ("baro error RMS (m)", rms("baro"), None, f"bias sigma {s.baro.bias_sigma_m}, noise {s.baro.noise_m}"),
        ("gyro error RMS (rad/s)", rms("gyro"), None,
         f"noise {s.imu.gyro_noise_radps}, bias sigma {s.imu.gyro_bias_sigma_radps}"),
        ("accel error RMS (m/s^2)", rms("acc"), None, f"noise {s.imu.accel_noise_mps2}"),
        ("sonar error RMS, good echoes (m)", rms("range_err"), None, f"noise {s.range.noise_m}"),
        ("sonar no-echo fraction", mean("range_none"), None, f"dropout {s.range.dropout_prob} + out of range"),
        ("sonar false-short fraction", mean("range_short"), None, f"false_short {s.range.false_short_prob}"),
    ]
    print(f"sensor_stats: scenario {sc.name}, seeds {a.seeds[0]}..{a.seeds[-1]} ({len(a.seeds)}), "
          f"{a.seconds:g} s each")
    print(f"{'quantity':<34} {'simulated':>10} {'thesis':>8}  configured")
    for name, val, th, note in rows:
        ths = f"{th:8.3f}" if th is not None else f"{'-':>8}"
        vs = f"{val:>10.4f}" if math.isfinite(val) else f"{'n/a':>10}"
        print(f"{name:<34} {vs} {ths}  {note}")
    print("(biases walk slowly (tau 2-10 min): RMS over few seeds scatters by tens of %; the thesis's")
    print(" Table 4.2 figures are one simulated flight.  Sonar rows are n/a above its max range.)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
