"""The demo's PNG: approach path and relative-position errors, from sitl truth + the daemon's record.

Truth (``python -m sitl --truth-log``) is on the autopilot's boot clock; the
flight record (:mod:`companion.flight_record`) is on the companion clock and
carries the daemon's TIMESYNC offset (``event`` lines named ``timesync``), so
``t_autopilot = t_companion + offset``.  The estimate plotted is the landing
core's relative position P_r in Q0 (``status`` of ``state`` lines); truth is
the pad centre minus the vehicle, rotated into Q0 by the true yaw (2.26).
Used only for evaluation: the daemon never sees truth.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np


def _truth(path: str | Path) -> dict[str, Any]:
    from sitl.truth_log import read_truth_log  # evaluation only: the daemon never imports sitl

    return read_truth_log(path)


def load_estimates(record_dir: str | Path) -> dict[str, Any]:
    from companion.flight_record import read_events

    t, rel, phase_t, phases = [], [], [], []
    offset = None
    last_phase = None
    for ev in read_events(record_dir):
        kind = ev.get("kind")
        if kind == "event" and ev.get("name") == "timesync" and ev.get("converged") and ev.get("offset_s") is not None:
            offset = float(ev["offset_s"])
        elif kind == "state":
            st = ev.get("status") or {}
            ph = ev.get("phase")
            if ph != last_phase:
                phase_t.append(float(st.get("t_s", ev["t"])))
                phases.append(str(ph))
                last_phase = ph
            if all(k in st for k in ("rel_x_m", "rel_y_m", "rel_z_m")):
                t.append(float(st.get("t_s", ev["t"])))
                rel.append([st["rel_x_m"], st["rel_y_m"], st["rel_z_m"]])
    return {
        "t": np.array(t),
        "rel": np.array(rel).reshape(-1, 3),
        "phase_t": np.array(phase_t),
        "phases": phases,
        "offset_s": offset,
    }


def true_rel_q0(truth: dict[str, Any]) -> np.ndarray:
    """Pad centre minus vehicle CG in Q0 (E rotated by the true yaw)."""
    from scipy.spatial.transform import Rotation

    q = truth["q"]  # w, x, y, z
    R = Rotation.from_quat(np.column_stack([q[:, 1], q[:, 2], q[:, 3], q[:, 0]]))
    fwd = R.apply([1.0, 0.0, 0.0])
    yaw = np.arctan2(fwd[:, 1], fwd[:, 0])
    d = truth["pad_p"] - truth["p"]
    c, s = np.cos(yaw), np.sin(yaw)
    return np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1], d[:, 2]])


def errors(truth: dict[str, Any], est: dict[str, Any]) -> tuple[np.ndarray, np.ndarray]:
    """(t on the autopilot clock, estimate - truth) at the estimate times."""
    if est["offset_s"] is None or len(est["t"]) == 0 or len(truth["t"]) < 2:
        return np.zeros(0), np.zeros((0, 3))
    t_ap = est["t"] + est["offset_s"]
    tr = true_rel_q0(truth)
    inside = (t_ap >= truth["t"][0]) & (t_ap <= truth["t"][-1])
    t_ap = t_ap[inside]
    true_at = np.column_stack([np.interp(t_ap, truth["t"], tr[:, k]) for k in range(3)])
    return t_ap, est["rel"][inside] - true_at


def plot(truth_path: str | Path, record_dir: str | Path | None, out_png: str | Path, title: str = "precland SITL demo") -> dict[str, float]:
    """Write the PNG; returns RMS errors per axis (NaN without a record)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    truth = _truth(truth_path)
    est = load_estimates(record_dir) if record_dir else None
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(13, 5.5))
    p, pad = truth["p"], truth["pad_p"]
    ax1.plot(p[:, 0], p[:, 1], label="quadrotor (truth)")
    ax1.plot(pad[:, 0], pad[:, 1], label="pad (truth)")
    if len(p):
        ax1.plot(p[0, 0], p[0, 1], "o", color="C0")
        ax1.plot(p[-1, 0], p[-1, 1], "x", color="C3", markersize=10, label="end")
    td = truth.get("touchdown")
    if td:
        ax1.set_title(f"approach (touchdown: on_pad={td.get('on_pad')}, error {td.get('error_m', math.nan):.3f} m)")
    else:
        ax1.set_title("approach")
    ax1.set_xlabel("east [m]")
    ax1.set_ylabel("north [m]")
    ax1.axis("equal")
    ax1.grid(True)
    ax1.legend(loc="best")
    rms = {"rms_x_m": math.nan, "rms_y_m": math.nan, "rms_z_m": math.nan}
    if est is not None:
        t_ap, err = errors(truth, est)
        t_desc = next((tp for tp, ph in zip(est["phase_t"], est["phases"]) if ph == "DESCENT"), None)
        in_desc = (t_ap >= t_desc + est["offset_s"]) if (t_desc is not None and est["offset_s"] is not None) else np.zeros(len(t_ap), bool)
        for k, name in enumerate("xyz"):
            if len(t_ap):
                ax2.plot(t_ap, err[:, k], label=f"{name} error (estimate - truth)")
                rms[f"rms_{name}_m"] = float(np.sqrt(np.mean(err[:, k] ** 2)))
                if in_desc.any():
                    rms[f"rms_descent_{name}_m"] = float(np.sqrt(np.mean(err[in_desc, k] ** 2)))
        if est["offset_s"] is not None:
            last_label = -math.inf
            span = float(np.ptp(t_ap)) if len(t_ap) else 1.0
            for tp, ph in zip(est["phase_t"] + est["offset_s"], est["phases"]):
                ax2.axvline(tp, color="0.6", linestyle=":")
                if tp - last_label > 0.04 * span:  # a burst of re-acquisitions: label only the first
                    ax2.text(tp, 0.98, f" {ph}", rotation=90, va="top", fontsize=8, transform=ax2.get_xaxis_transform())
                    last_label = tp
    ax2.set_title("relative position error in Q0 (2.26)")
    ax2.set_xlabel("autopilot time [s]")
    ax2.set_ylabel("[m]")
    ax2.grid(True)
    ax2.legend(loc="best")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(out_png, dpi=110)
    plt.close(fig)
    return rms
