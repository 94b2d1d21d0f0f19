"""Markdown + PNG report of a campaign (issue 6).

``write_report(rows, summary, out_dir, command="...")`` writes ``report.md``
and the figures beside ``summary.json``:

- ``success_by_scenario.png``: success rate per scenario (with run counts);
- ``touchdown_scatter.png``: touchdown points in the pad frame M, per scenario;
- ``success_vs_speed_wind.png``: success rate against target speed and mean wind;
- ``touchdown_error_box.png``: touchdown error distribution per scenario;
- per-scenario example flights (3-D approach and relative errors, thesis
  Figs 4.6 / 4.7 / 4.14) when the campaign was asked to plot a seed
  (``plots/*.png``, drawn by the lockstep harness).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from harness.fly import THESIS_TABLE_4_2
from harness.goals import goal_for, verdict

#: The Table 4.2 rows: (label, summary key, thesis key, unit).
TABLE_4_2_ROWS = (
    ("Rendezvous", "Along Track", "rms_rendezvous_along_track_mps", "rendezvous_along_track_mps", "m/s"),
    ("Rendezvous", "Cross Track", "rms_rendezvous_cross_track_m", "rendezvous_cross_track_m", "m"),
    ("Target Acquisition", "X-Position", "rms_acquisition_x_m", "acquisition_x_m", "m"),
    ("Target Acquisition", "Y-Position", "rms_acquisition_y_m", "acquisition_y_m", "m"),
    ("Target Tracking", "X-Position", "rms_tracking_x_m", "tracking_x_m", "m"),
    ("Target Tracking", "Y-Position", "rms_tracking_y_m", "tracking_y_m", "m"),
    ("Quadrotor GPS", "X-Position", "rms_gps_x_m", "gps_x_m", "m"),
    ("Quadrotor GPS", "Y-Position", "rms_gps_y_m", "gps_y_m", "m"),
    ("Magnetometer", "Yaw", "rms_mag_yaw_deg", "mag_yaw_deg", "deg"),
)


def _lifted(s: dict) -> str:
    """'k of n' lifted off after contact; '-' when no run of the row measured it."""
    n = s.get("lift_measured", 0)
    return f"{s.get('lifted_after_contact', 0)} of {n}" if n else "-"


def _fmt(x: Any, nd: int = 3) -> str:
    if x is None:
        return "–"
    try:
        v = float(x)
    except (TypeError, ValueError):
        return str(x)
    if not math.isfinite(v):
        return "–"
    return f"{v:.{nd}f}"


def _scenario_facts(name: str) -> dict[str, float]:
    """Target speed and mean wind of a scenario (from its config; for the success plots)."""
    try:
        from sitl.scenario import load_scenario

        sc = load_scenario(name.split("@", 1)[0])  # a grid row "scenario@lander" (harness.campaign)
        return {
            "target_speed_mps": float(sc.target.speed_mps),
            "wind_mps": float(np.linalg.norm(sc.wind.base_e_mps[:2])),
            "gust_w20_mps": float(sc.wind.w20_mps),
            "description": sc.description,
        }
    except Exception:  # noqa: BLE001 - a report must not die on one odd scenario file
        return {"target_speed_mps": float("nan"), "wind_mps": float("nan"), "gust_w20_mps": float("nan"),
                "description": ""}


def scenario_styles(names: Sequence[str]) -> dict[str, tuple[Any, str]]:
    """A distinct (colour, marker) per scenario: 10 colours x 4 markers before one repeats."""
    import matplotlib

    cmap = matplotlib.colormaps["tab10"]
    markers = "osD^"
    return {n: (cmap(i % 10), markers[(i // 10) % len(markers)]) for i, n in enumerate(names)}


def _plots(rows: Sequence[dict[str, Any]], summary: Sequence[dict[str, Any]], out: Path,
           facts: dict[str, dict[str, float]]) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    made = []
    names = [s["scenario"] for s in summary]

    fig, ax = plt.subplots(figsize=(10, 4.5))
    sr = [100.0 * s["success_rate"] for s in summary]
    bars = ax.bar(range(len(names)), sr, color="tab:green")
    for b, s in zip(bars, summary):
        ax.text(b.get_x() + b.get_width() / 2, b.get_height() + 1, f"{s['runs']}", ha="center", fontsize=7)
    ax.set_xticks(range(len(names)), names, rotation=40, ha="right", fontsize=8)
    ax.set_ylabel("success rate [%] (runs above bars)")
    ax.set_ylim(0, 110)
    ax.grid(True, axis="y", alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "success_by_scenario.png", dpi=90)
    plt.close(fig)
    made.append("success_by_scenario.png")

    fig, ax = plt.subplots(figsize=(6.5, 6))
    cmap = plt.get_cmap("tab20")
    for i, sc in enumerate(names):
        pts = [(r["touchdown"]["pad_x_m"], r["touchdown"]["pad_y_m"], r["touchdown"].get("on_pad"))
               for r in rows if r.get("scenario") == sc and isinstance(r.get("touchdown"), dict)
               and r["touchdown"].get("pad_x_m") is not None]
        if not pts:
            continue
        p = np.array([(a, b) for a, b, _ in pts], dtype=float)
        ax.scatter(p[:, 1], p[:, 0], s=12, color=cmap(i % 20), label=sc)
    th = np.linspace(0, 2 * np.pi, 100)
    ax.plot(0.1 * np.cos(th), 0.1 * np.sin(th), "k--", lw=0.8, label="0.10 m goal")
    ax.plot([-0.5, 0.5, 0.5, -0.5, -0.5], [-0.5, -0.5, 0.5, 0.5, -0.5], "k-", lw=0.8, label="1 m square (deck sizes vary)")
    ax.set_xlabel("pad y (left) [m]")
    ax.set_ylabel("pad x (forward) [m]")
    ax.set_aspect("equal")
    ax.invert_xaxis()  # y left: draw as seen from above with x up
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=6, loc="upper right")
    ax.set_title("touchdown points in the pad frame")
    fig.tight_layout()
    fig.savefig(out / "touchdown_scatter.png", dpi=90)
    plt.close(fig)
    made.append("touchdown_scatter.png")

    fig, axs = plt.subplots(1, 2, figsize=(13, 4.2))
    # One colour + marker per scenario in both panels and a legend beside them: scenarios at the
    # same speed / wind and success rate sit on one point, where text labels printed over each other.
    styles = scenario_styles(names)
    for s in summary:
        f = facts[s["scenario"]]
        color, marker = styles[s["scenario"]]
        for j, (ax, k, lab) in enumerate(((axs[0], "target_speed_mps", "target speed [m/s]"),
                                          (axs[1], "wind_mps", "mean wind [m/s]"))):
            if math.isfinite(f[k]):
                ax.scatter(f[k], 100 * s["success_rate"], s=30, color=color, marker=marker, alpha=0.85,
                           label=s["scenario"].replace("campaign_", "") if j == 0 else None)
                ax.set_xlabel(lab)
    speed = sorted((facts[s["scenario"]]["target_speed_mps"], 100 * s["success_rate"]) for s in summary
                   if s["scenario"].startswith("campaign_speed_"))
    if speed:
        axs[0].plot(*zip(*speed), "k-", lw=0.8, alpha=0.6, label="speed sweep")
    for ax in axs:
        ax.set_ylabel("success rate [%]")
        ax.set_ylim(-5, 105)
        ax.grid(True, alpha=0.3)
    fig.tight_layout(rect=(0, 0, 0.87, 1))
    fig.legend(*axs[0].get_legend_handles_labels(), loc="center right", fontsize=7, frameon=False)
    fig.savefig(out / "success_vs_speed_wind.png", dpi=90)
    plt.close(fig)
    made.append("success_vs_speed_wind.png")

    fig, ax = plt.subplots(figsize=(10, 4.5))
    data = [[float(r["touchdown_error_m"]) for r in rows if r.get("scenario") == sc
             and r.get("touchdown_error_m") is not None and math.isfinite(float(r["touchdown_error_m"]))]
            for sc in names]
    ax.boxplot([d if d else [np.nan] for d in data], showfliers=True)
    ax.set_xticks(range(1, len(names) + 1), names, rotation=40, ha="right", fontsize=8)
    ax.axhline(0.10, color="r", ls="--", lw=0.8, label="0.10 m goal")
    ax.set_ylabel("touchdown error [m]")
    ax.set_yscale("log")
    ax.legend(fontsize=8)
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "touchdown_error_box.png", dpi=90)
    plt.close(fig)
    made.append("touchdown_error_box.png")
    return made


def _speed_section(rows: Sequence[dict[str, Any]], summary: Sequence[dict[str, Any]]) -> list[str]:
    """Simulated seconds per wall second of each worker process, per scenario (from the rows, so it
    survives resuming).  Each worker is one single-threaded process, so wall ~ its CPU on a core."""
    out = ["\n## Speed (simulated s per wall s of one worker process)\n",
           "| scenario | runs | sim s / run | wall s / run | real-time factor |", "|---|---|---|---|---|"]
    tot_sim = tot_wall = 0.0
    for s in summary:
        g = [r for r in rows if r.get("scenario") == s["scenario"] and r.get("outcome") != "error"]
        sim = sum(float(r.get("sim_time_s") or 0.0) for r in g)
        wall = sum(float(r.get("wall_time_s") or 0.0) for r in g)
        if not g or wall <= 0:
            continue
        tot_sim, tot_wall = tot_sim + sim, tot_wall + wall
        out.append(f"| {s['scenario']} | {len(g)} | {sim / len(g):.1f} | {wall / len(g):.2f} | {sim / wall:.1f}x |")
    if tot_wall > 0:
        out.append(f"| **all** | {sum(1 for r in rows if r.get('outcome') != 'error')} | | "
                   f"{tot_wall:.0f} s in all | {tot_sim / tot_wall:.1f}x |")
    out.append("\nWall time of `harness.fly.fly` inside the worker (excludes process start-up); "
               "the rows' `worker` field says which host and process flew each run.")
    return out


def write_report(rows: Sequence[dict[str, Any]], summary: Sequence[dict[str, Any]], out_dir: str | Path,
                 *, command: str = "", elapsed_s: float | None = None, workers: str = "",
                 code_version: str = "") -> Path:
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    facts = {s["scenario"]: _scenario_facts(s["scenario"]) for s in summary}
    figs = _plots(rows, summary, out, facts) if summary else []
    visions = sorted({str(r.get("vision")) for r in rows})
    landers = sorted({str(r.get("lander")) for r in rows if r.get("lander")})
    L: list[str] = []
    L.append("# precland campaign report\n")
    if command:
        L.append(f"Regenerate with:\n\n```\n{command}\n```\n")
    L.append(f"{len(rows)} lockstep landings over {len(summary)} scenarios; vision: {', '.join(visions)}; "
             f"landing-core config: {', '.join(landers) or 'lander (Table 4.1)'}. "
             "Every run is deterministic for its seed (`runs.json` holds each run; `summary.json` the rows below).")
    if code_version:
        many = "," in code_version
        L.append(f" Code: commit{'s' if many else ''} {code_version} (each row records its own"
                 + ("; `+dirty` = flown with uncommitted edits outside docs/" if "+dirty" in code_version else "")
                 + ").")
    if elapsed_s is not None:
        L.append(f" This invocation's wall time: {elapsed_s:.0f} s ({workers}); runs already in `runs.jsonl` "
                 "were not flown again (see Speed below for the per-run figures).")
    errors = [r for r in rows if r.get("outcome") == "error"]
    if errors:
        L.append(f" {len(errors)} runs crashed (outcome `error`, counted as failures; see runs.json).")
    L.append("\n\nSuccess = touchdown on the pad surface without an abort. Touchdown error = horizontal "
             "distance of the vehicle's centre of gravity from the pad centre; v_rel = horizontal speed relative "
             "to the deck. Tracking RMS = true relative position during TRACKING/DESCENT/FINAL (Table 4.2); "
             "est. err = relative estimator minus truth over the same span; vel. lag = cross-correlation lag of "
             "estimated behind true relative velocity. `synthetic` vision = the thesis's measurement model (2.27): "
             "truth levelled with the *estimated* attitude plus 3 cm noise, delivered after the camera delay; "
             "`--vision rendered` flies rendered frames through the AprilTag tracker instead.")
    L.append("\n\n## Per scenario\n")
    L.append("| scenario | runs | success | touchdown err p50 / p95 / max [m] | touchdown v_rel p50 [m/s] "
             "| time to land p50 [s] | tracking RMS x / y [m] | est. err RMS x / y [m] | vel. lag p50 [s] |")
    L.append("|---|---|---|---|---|---|---|---|---|")
    for s in summary:
        L.append(
            f"| {s['scenario']} | {s['runs']} | {100 * s['success_rate']:.0f} % | "
            f"{_fmt(s['touchdown_error_p50_m'])} / {_fmt(s['touchdown_error_p95_m'])} / {_fmt(s['touchdown_error_max_m'])} | "
            f"{_fmt(s['touchdown_vh_rel_p50_mps'], 2)} | {_fmt(s['time_to_land_p50_s'], 1)} | "
            f"{_fmt(s['rms_tracking_x_m'])} / {_fmt(s['rms_tracking_y_m'])} | "
            f"{_fmt(s['rms_tracking_est_err_x_m'])} / {_fmt(s['rms_tracking_est_err_y_m'])} | "
            f"{_fmt(s['velocity_lag_p50_s'], 3)} |"
        )
    L.append("\n## The last metre (issue 12)\n")
    L.append("Touchdown vertical speed (p95 of the descent speed at contact, m/s down), contacts off the pad "
             "faster than 1 m/s down, the blind stretch before touchdown (time since the last pad fix; the "
             "relative estimate's error grown over it) and the tilt command's 1-5 Hz band in DESCENT "
             "(harness/metrics.py). Runs without a touchdown have no blind stretch. Lifted off: runs whose feet "
             "rose more than 5 cm above the surface under them in the 1.5 s after the first contact (the "
             "landing is scored at that contact; what follows is not), of the runs that measured it.\n")
    L.append("| scenario | touchdown v_z p95 [m/s down] | off-pad contacts > 1 m/s | blind time p50 / max [s] "
             "| blind drift p50 / max [m] | tilt 1-5 Hz RMS p50 / p95 [deg] | lifted off after contact |")
    L.append("|---|---|---|---|---|---|---|")
    for s in summary:
        L.append(
            f"| {s['scenario']} | {_fmt(s.get('touchdown_descent_speed_p95_mps'), 2)} | {s.get('hard_off_pad_contacts', 0)} | "
            f"{_fmt(s.get('blind_time_p50_s'), 2)} / {_fmt(s.get('blind_time_max_s'), 2)} | "
            f"{_fmt(s.get('blind_drift_p50_m'))} / {_fmt(s.get('blind_drift_max_m'))} | "
            f"{_fmt(s.get('tilt_cmd_band_rms_p50_deg'), 2)} / {_fmt(s.get('tilt_cmd_band_rms_p95_deg'), 2)} | "
            f"{_lifted(s)} |"
        )
    goal_rows = [(s, goal_for(s["scenario"])) for s in summary]
    goal_rows = [(s, g) for s, g in goal_rows if g is not None]
    if goal_rows:
        L.append("\n## Against the issues' goals\n")
        L.append("Each row the open issues set a goal for (harness/goals.py: issue 11's rows with the default "
                 "lander; issue 12's airframes, mismatches, fast cars and single-tag pads, and the Pelican's "
                 "thesis and strong-wind rows), the goal, and what the row misses of it.\n")
        L.append("| scenario | issue | goal | runs | success | p95 [m] | v_z p95 [m/s] | verdict |")
        L.append("|---|---|---|---|---|---|---|---|")
        for s, g in goal_rows:
            miss = verdict(g, s)
            L.append(f"| {s['scenario']} | {g.issue} | {g.text()} | {s['runs']} | {100 * s['success_rate']:.0f} % | "
                     f"{_fmt(s['touchdown_error_p95_m'])} | {_fmt(s.get('touchdown_descent_speed_p95_mps'), 2)} | "
                     f"{'met' if not miss else 'missed: ' + '; '.join(miss)} |")
    L.append("\nScenario definitions (config/scenarios/):\n")
    for s in summary:
        L.append(f"- **{s['scenario']}**: {facts[s['scenario']].get('description', '')}")

    th = next((s for s in summary if s["scenario"] == "thesis"), None)
    if th is not None:
        L.append("\n## Thesis simulation: Table 4.2 layout (RMS over runs)\n")
        L.append("| stage | quantity | precland | thesis (Ling 2014) |")
        L.append("|---|---|---|---|")
        for stage, q, key, tkey, unit in TABLE_4_2_ROWS:
            L.append(f"| {stage} | {q} ({unit}) | {_fmt(th.get(key), 4)} | {_fmt(THESIS_TABLE_4_2.get(tkey), 4)} |")
        L.append(
            "\nWhat each precland row measures (the thesis does not define its rows): along track = the v_m "
            "flown at each step (it adapts to fast targets) minus the ground speed along the intercept heading, "
            "including the climb-out acceleration from hover; cross track = the guidance's own cross-track "
            "error; acquisition and tracking = the TRUE horizontal vehicle-to-pad position over the whole "
            "stage. Acquisition starts at the 15 m hand-over radius, as in 4.3.1, so its RMS cannot be below "
            "a few metres by this definition: a straight closing from 15 m alone gives 15/sqrt(3) = 8.7 m. "
            "The thesis's 1.17 / 3.0 m over 4.4 s suggest it scored something else there (perhaps the GPS "
            "relative error of its Fig 4.7); the rows are beside each other for the layout, not as equals."
        )

    L.extend(_speed_section(rows, summary))
    L.append("\n## Why runs did not land\n")
    any_fail = False
    for s in summary:
        if not s["failure_reasons"]:
            continue
        any_fail = True
        L.append(f"**{s['scenario']}** (outcomes: " + ", ".join(f"{k} {v}" for k, v in sorted(s["outcomes"].items())) + ")\n")
        for why, n in sorted(s["failure_reasons"].items(), key=lambda kv: -kv[1])[:8]:
            L.append(f"- {n} x {why}")
        L.append("")
    if not any_fail:
        L.append("Every run landed on the pad.")

    L.append("\n## Figures\n")
    for f in figs:
        L.append(f"![{f}]({f})\n")
    plots = sorted((out / "plots").glob("*.png")) if (out / "plots").exists() else []
    if plots:
        L.append("\n### Example flights (3-D approach and relative errors, cf. thesis Figs 4.6, 4.7, 4.14)\n")
        for p in plots:
            L.append(f"![{p.stem}](plots/{p.name})\n")
    path = out / "report.md"
    path.write_text("\n".join(L) + "\n", encoding="utf-8")
    return path
