#!/usr/bin/env python3
"""The tracker's CPU per frame (``PadTracker.process``, thread CPU time), this tree against another, alternating.

    python scripts/bench_tracker.py --compare /path/to/other/checkout [--rounds 4] [--json]

Two frame sets, rendered once by this tree's sitl camera (the renderer is not what is measured):

- ``windowed_752``: ``scripts/bench_vision.py``'s 752x480 throughput frames (1-20 m, tilted, with a
  prediction 5 cm + 2 % of range off), 3 passes: the figure behind its ``windowed_752_p50_ms`` / ``_p99_ms``;
- ``hover_4m``: ``scripts/bench_latency.py``'s pipeline frames (hovering at 4 m), the tracker fed its own
  last observation as the prediction, 6 passes: the daemon's steady tracking.

Each tree is measured in a fresh process (``--tree DIR`` puts its sources first on the path), the trees
alternating ``--rounds`` times, so a load that changes during the run hits both alike.  Thread CPU time, one
core pinned, OpenCV at one thread: wall time on a shared machine says more about the neighbours.  One table;
with ``--json`` one JSON line: per tree and set ``mean_ms``, ``p50_ms``, ``p99_ms`` (the mean over rounds), and
``paired_change_pct`` (this tree against ``--compare``, mean of the per-round ratios).
"""

from __future__ import annotations

import argparse
import json
import os
import pickle
import subprocess
import sys
import tempfile
import time
from pathlib import Path

THIS = Path(__file__).resolve().parents[1]
SETS = ("windowed_752", "hover_4m")
STATS = ("mean", "p50", "p99")


def _tree_first(tree: Path) -> None:
    sys.path.insert(0, str(tree))


def render_sets(path: Path, seed: int, quick: bool = False) -> None:
    """Both frame sets, pickled: (camera name, [(image, attitude quaternion xyzw, prediction or None)])."""
    _tree_first(THIS)
    sys.path.insert(0, str(THIS / "scripts"))
    import bench_latency as bl
    import bench_vision as bv
    from scipy.spatial.transform import Rotation

    frames, _, _, _ = bv.make_frames("ueye752", 12 if quick else 120, seed + 5)  # = bench_vision's throughput frames
    sets = {"windowed_752": ("ueye752", [(img, R.as_quat(), pred) for img, R, pred in frames])}
    images, _, _ = bl._render_frames(6 if quick else 45, 4.0, seed)
    q = Rotation.from_euler("z", 0.4).as_quat()  # = the pipeline's level attitude
    sets["hover_4m"] = ("ueye752", [(img, q, None) for img in images])
    path.write_bytes(pickle.dumps(sets))


def measure(frames_file: Path) -> dict[str, dict[str, float]]:
    """In the child: thread CPU of every ``process`` call, per set."""
    import cv2
    import numpy as np
    from scipy.spatial.transform import Rotation

    import vision
    from vision.camera_model import load_camera

    cv2.setNumThreads(1)
    try:
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    except (AttributeError, OSError):
        pass
    sets = pickle.loads(frames_file.read_bytes())
    out: dict[str, dict[str, float]] = {"vision": {"path": vision.__file__}}  # type: ignore[dict-item]
    for name, (cam, frames) in sets.items():
        model, ext = load_camera(cam)
        trk = vision.PadTracker(model, vision.load_pad_layout("default"), None, ext.R_q_c, ext.p_q_c_m)
        lat: list[float] = []
        for _ in range(3 if name == "windowed_752" else 6):
            own = None
            for k, (img, q, pred) in enumerate(frames):
                R = Rotation.from_quat(q)
                c0 = time.thread_time()
                obs = trk.process(vision.Frame(k, float(k), img), R, pred if pred is not None else own)
                lat.append(time.thread_time() - c0)
                own = getattr(obs, "p_rel_q0_m", None)
        a = np.asarray(lat) * 1e3
        out[name] = {"mean": float(a.mean()), "p50": float(np.percentile(a, 50)), "p99": float(np.percentile(a, 99))}
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--compare", help="another checkout of this project, measured alternately with this one")
    ap.add_argument("--rounds", type=int, default=4)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--quick", action="store_true", help="a few frames (for tests)")
    ap.add_argument("--tree", help=argparse.SUPPRESS)  # child: the sources measured
    ap.add_argument("--frames-file", help=argparse.SUPPRESS)  # child: the rendered sets
    args = ap.parse_args(argv)
    if args.frames_file:  # the child
        _tree_first(Path(args.tree or THIS).resolve())
        print(json.dumps(measure(Path(args.frames_file))))
        return 0
    trees = [("this", THIS)]
    if args.compare:
        other = Path(args.compare).resolve()
        if not (other / "vision" / "tracker.py").exists():
            print(f"bench_tracker: --compare {other}: no vision/tracker.py there (expected a checkout of this project)",
                  file=sys.stderr)
            return 2
        trees.append(("compare", other))
    with tempfile.TemporaryDirectory(prefix="bench-tracker-") as tmp:
        ff = Path(tmp) / "frames.pkl"
        render_sets(ff, args.seed, args.quick)
        runs: dict[str, list[dict]] = {name: [] for name, _ in trees}
        for rnd in range(max(1, args.rounds)):
            for name, tree in (trees if rnd % 2 == 0 else trees[::-1]):
                r = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--tree", str(tree),
                                    "--frames-file", str(ff)], cwd=tree, capture_output=True, text=True, timeout=900)
                lines = [ln for ln in r.stdout.splitlines() if ln.startswith("{")]
                if r.returncode != 0 or not lines:
                    print(f"bench_tracker: {name} ({tree}) failed: {(r.stderr.strip().splitlines() or ['no output'])[-1]}",
                          file=sys.stderr)
                    return 1
                got = json.loads(lines[-1])
                if not Path(got["vision"]["path"]).resolve().is_relative_to(tree):
                    print(f"bench_tracker: {name} measured {got['vision']['path']}, not {tree}'s sources", file=sys.stderr)
                    return 1
                runs[name].append(got)
    res: dict[str, object] = {"rounds": max(1, args.rounds), "load_avg_1min_end": os.getloadavg()[0]}
    print(f"# PadTracker.process thread CPU per frame, ms; {res['rounds']} alternating round(s); "
          f"load average {os.getloadavg()[0]:.1f} at the end")
    print("| set | tree | mean | p50 | p99 |")
    print("|---|---|---:|---:|---:|")
    for s in SETS:
        for name, tree in trees:
            m = {k: sum(r[s][k] for r in runs[name]) / len(runs[name]) for k in STATS}
            res.setdefault(name, {})[s] = {f"{k}_ms": round(v, 4) for k, v in m.items()}  # type: ignore[union-attr]
            print(f"| {s} | {name} ({tree}) | {m['mean']:.3f} | {m['p50']:.3f} | {m['p99']:.3f} |")
        if args.compare:
            ch = {k: 100.0 * sum(a[s][k] / b[s][k] - 1.0 for a, b in zip(runs["this"], runs["compare"])) / len(runs["this"])
                  for k in STATS}
            res.setdefault("paired_change_pct", {})[s] = {k: round(v, 2) for k, v in ch.items()}  # type: ignore[union-attr]
            print(f"| {s} | this vs compare | {ch['mean']:+.1f} % | {ch['p50']:+.1f} % | {ch['p99']:+.1f} % |")
    if args.json:
        print(json.dumps(res, sort_keys=True))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
