#!/usr/bin/env python3
"""How high and how low each shipped pad is seen by each shipped camera (issue 12, "the last metre").

Measured with the real chain, not geometry: sitl's renderer (``CameraSim``: noise bank, gain
jitter, a little motion blur from hover-sized body rates and velocity) renders the frame from the
vehicle's pose through the camera's extrinsic T_C^Q (4.12) -- the camera sits ``t_q_c_m`` from the
CG, 6 cm ahead and 9 cm below it on every shipped camera -- and ``vision.PadTracker`` measures it.

For each camera (config/cameras/*.yaml) x pad (config/pads/*.yaml) x condition:
  - highest: the greatest height at which the pad is acquired by the tracker's *search* (no
    prediction: full frame, the search decimation), i.e. what the rendezvous / acquisition at
    ``height.cruise_height_m`` needs; and which tag(s) the pose used there;
  - lowest: the smallest height at which some tag is still measured by the tracker *tracking* (the
    true P_r plus 2 cm noise as its prediction: windowed, search on a window miss), i.e. where the
    pad leaves the view in the final descent (``tracking.blind_height_m`` must be above it);
  - gaps: coarse heights between the two (more than 15 % from either) where the tracking tracker
    missed (a pad seen continuously from the highest to the lowest height has none).
Heights are of the vehicle's CG above the deck (the lander's height, (2.26)'s P_r z); the JSON also
gives the camera's height.  Each frame: the CG wanders N(0, 0.01 + 0.01 h) m horizontally (hover;
and the tag falls on different pixel phases), body rates ~0.1 rad/s, velocity ~0.2 m/s.  Conditions: ``centred`` -- level, CG over the landing point (pad
origin), vehicle yaw = pad yaw; ``offset`` -- CG 0.3 m off the landing point along the pad's x axis
and pitched 10 deg so the optical axis swings further from the pad (a vehicle braking above the pad).

A height counts as detected when at least ``--need`` of ``--frames`` frames (default 2 of 3) give a
PadObservation.  Coarse grid of heights, then bisection at each limit (to 2 % of the height for
the highest, 1 cm for the lowest).  Seeded: the same ``--seed`` gives the same table.

Usage: pad_visibility.py [--json] [--seed N] [--cameras a,b] [--pads a,b] [--frames N --need K]
--json ends the output with ONE JSON line: {"seed", "frames", "need", "rows": [...]}.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import zlib
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # this tree's packages, not an installed copy's

from estimation.measurements import PadObservation  # noqa: E402
from harness.vision_rig import VisionRig  # noqa: E402
from sitl.camera.geometry import true_p_rel_q0  # noqa: E402
from vision import Frame, PadTracker  # noqa: E402

#: Coarse heights of the CG above the deck, m (the lowest: the camera 3 cm above the deck).
GRID_M = (0.12, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.5, 0.6, 0.8, 1.0, 1.25, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0,
          6.0, 8.0, 10.0, 12.5, 15.0, 20.0, 25.0, 30.0, 40.0)
HIGH_REL_TOL = 0.02
LOW_ABS_TOL_M = 0.01
PREDICTION_SIGMA_M = 0.02  # the tracking tracker's prediction error (a converged relative estimator)
OMEGA_SIGMA_RADPS = 0.1  # hover-sized body rates and velocity: the renderer's motion blur
VEL_SIGMA_MPS = 0.2
GAP_BAND = 0.15
#: per-frame horizontal wander of the CG, m: a + b h.  A hovering vehicle is never exactly still, and
#: near the search limit whether a ~15 px tag decodes depends on where it falls on the pixel grid
#: (measured, hd1280 default pad, one fixed pose per height: the limit moved 28-36 m with 0.1-1.5 m
#: of offset), so the vote is over a few positions, not one lucky or unlucky one.
WANDER_M = (0.01, 0.01)


@dataclass(frozen=True)
class Condition:
    """Where the vehicle is relative to the landing point: CG offset along the pad's x, pitch."""

    name: str
    offset_x_m: float = 0.0
    pitch_away_deg: float = 0.0  # optical axis swung away from the pad by this much

    def vehicle_pose(self, h_m: float) -> tuple[Rotation, np.ndarray]:
        """(R_e_q, p_e_q_m) with the pad frame = E at the origin, CG ``h_m`` above the deck.

        Q is x forward, y left, z up; pitching by -a about y turns body -z (the shipped cameras'
        optical axis) towards +x, away from a pad lying at -x of a vehicle offset to +x."""
        sign = 1.0 if self.offset_x_m >= 0.0 else -1.0
        R_e_q = Rotation.from_euler("y", -sign * self.pitch_away_deg, degrees=True)
        return R_e_q, np.array([self.offset_x_m, 0.0, h_m])


CONDITIONS = (Condition("centred"), Condition("offset", offset_x_m=0.3, pitch_away_deg=10.0))


@dataclass(frozen=True)
class Sample:
    """One height: detected (``need`` of the frames) and the tags the pose used, most common first."""

    h_m: float
    detected: bool
    hits: int
    frames: int
    tags: tuple[int, ...]


class Probe:
    """Renders frames at a height for one (camera, pad, condition) and runs the tracker on them."""

    def __init__(self, camera: str, pad: str, cond: Condition, seed: int, frames: int = 3, need: int = 2) -> None:
        if not 1 <= need <= frames:
            raise ValueError(f"need must be in 1..frames ({frames}), got {need}")
        # one stream per (camera, pad, condition): a row's numbers do not depend on which others run
        ss = np.random.SeedSequence([int(seed), zlib.crc32(f"{camera}|{pad}|{cond.name}".encode())])
        sim_ss, own_ss = ss.spawn(2)
        self.rig = VisionRig.build(camera, pad, np.random.default_rng(sim_ss))
        self.rng = np.random.default_rng(own_ss)
        self.cond = cond
        self.frames, self.need = int(frames), int(need)
        self.search: PadTracker = self.rig.tracker()
        self.track: PadTracker = self.rig.tracker()
        self.k = 0
        self.camera_below_cg_m = -float(self.rig.ext.p_q_c_m[2])  # level vehicle

    def sample(self, h_m: float, tracking: bool) -> Sample:
        """``tracking``: the tracker gets the true P_r (+ noise) as prediction; else it searches."""
        R_e_q, p_e_q0 = self.cond.vehicle_pose(h_m)
        R_e_m, p_e_m = Rotation.identity(), np.zeros(3)
        trk = self.track if tracking else self.search
        hits, misses, tags = 0, 0, Counter()
        while hits < self.need and misses <= self.frames - self.need:  # stop once the vote is decided
            p_e_q = p_e_q0 + np.array([*self.rng.normal(0.0, WANDER_M[0] + WANDER_M[1] * h_m, 2), 0.0])
            img = self.rig.render_body(R_e_q, p_e_q, R_e_m, p_e_m, t_s=0.0,
                                       omega_q_radps=self.rng.normal(0.0, OMEGA_SIGMA_RADPS, 3),
                                       v_e_mps=self.rng.normal(0.0, VEL_SIGMA_MPS, 3))
            pred = None
            if tracking:
                pred = true_p_rel_q0(R_e_q, p_e_q, p_e_m) + self.rng.normal(0.0, PREDICTION_SIGMA_M, 3)
            obs = trk.process(Frame(self.k, 0.0, img), R_e_q, pred)
            self.k += 1
            if isinstance(obs, PadObservation) and trk.last_pose is not None:
                hits += 1
                tags[tuple(sorted(trk.last_pose.tag_ids))] += 1
            else:
                misses += 1
        best = tags.most_common(1)[0][0] if tags else ()
        return Sample(h_m, hits >= self.need, hits, hits + misses, best)


def _limit(probe: Probe, heights: list[float], tracking: bool, tol_m) -> tuple[Sample | None, bool]:
    """Walk ``heights`` (from the far side) to the first detected one, then bisect between it and the
    last miss before it until they are within ``tol_m(hit height)``.  Returns (the detected sample at the
    limit, at_end); at_end = detected at the very first height (the limit lies beyond the grid)."""
    miss: Sample | None = None
    for h in heights:
        hit = probe.sample(h, tracking=tracking)
        if hit.detected:
            break
        miss = hit
    else:
        return None, False
    if miss is None:
        return hit, True
    miss_h = miss.h_m
    while abs(miss_h - hit.h_m) > tol_m(hit.h_m):
        mid = probe.sample(0.5 * (hit.h_m + miss_h), tracking=tracking)
        if mid.detected:
            hit = mid
        else:
            miss_h = mid.h_m
    return hit, False


def highest(probe: Probe, grid=GRID_M, rel_tol: float = HIGH_REL_TOL) -> tuple[Sample | None, bool]:
    """The highest detected height by search: scan down the grid, then bisect to the first miss above.
    Returns (sample, capped); capped = detected at the top of the grid (the limit is higher)."""
    return _limit(probe, sorted(grid, reverse=True), False, lambda h: rel_tol * h)


def lowest(probe: Probe, grid=GRID_M, abs_tol_m: float = LOW_ABS_TOL_M) -> tuple[Sample | None, bool]:
    """The lowest detected height while tracking: scan up the grid, then bisect to the last miss below.
    Returns (sample, floored); floored = detected at the bottom of the grid (the limit is lower)."""
    return _limit(probe, sorted(grid), True, lambda h: abs_tol_m)


def gaps(probe: Probe, low_m: float, high_m: float, grid=GRID_M, band: float = GAP_BAND) -> list[float]:
    """Coarse heights between the two limits where the tracking tracker missed, leaving out the
    ``band`` (relative) next to each limit: detection fades there over ~10 % of the height (the vote is
    a coin toss right at a limit), which is the limit's own width, not a hole in the coverage."""
    lo, hi = low_m * (1.0 + band), high_m * (1.0 - band)
    return [h for h in grid if lo < h < hi and not probe.sample(h, tracking=True).detected]


def measure(camera: str, pad: str, cond: Condition, seed: int, frames: int = 3, need: int = 2) -> dict:
    """One row: the highest (search) and lowest (tracking) detection heights, tags, gaps."""
    probe = Probe(camera, pad, cond, seed, frames, need)
    hi, capped = highest(probe)
    lo, floored = lowest(probe)
    gap = gaps(probe, lo.h_m, hi.h_m) if hi is not None and lo is not None else []
    dz = probe.camera_below_cg_m
    return {
        "camera": camera, "pad": pad, "condition": cond.name,
        "offset_x_m": cond.offset_x_m, "pitch_away_deg": cond.pitch_away_deg,
        "highest_cg_m": None if hi is None else round(hi.h_m, 3),
        "highest_camera_m": None if hi is None else round(hi.h_m - dz, 3),
        "highest_tags": [] if hi is None else list(hi.tags), "highest_capped": capped,
        "lowest_cg_m": None if lo is None else round(lo.h_m, 3),
        "lowest_camera_m": None if lo is None else round(lo.h_m - dz, 3),
        "lowest_tags": [] if lo is None else list(lo.tags), "lowest_floored": floored,
        "gaps_cg_m": gap, "frames_rendered": probe.k,
    }


def _fmt(row: dict, which: str) -> str:
    h = row[f"{which}_cg_m"]
    if h is None:
        return "never"
    mark = {"highest": ">= " if row["highest_capped"] else "", "lowest": "<= " if row["lowest_floored"] else ""}[which]
    return f"{mark}{h:.2f} / {','.join(str(t) for t in row[f'{which}_tags'])}"


def names(kind: str) -> list[str]:
    return sorted(p.stem for p in (ROOT / "config" / kind).glob("*.yaml"))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json", action="store_true", help="end with one JSON line of every row")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--cameras", default="", help="comma-separated camera names (default: all shipped)")
    ap.add_argument("--pads", default="", help="comma-separated pad names (default: all shipped)")
    ap.add_argument("--frames", type=int, default=3, help="frames rendered per height")
    ap.add_argument("--need", type=int, default=2, help="frames with a detection for a height to count")
    args = ap.parse_args(argv)
    if not 1 <= args.need <= args.frames:
        ap.error(f"--need must be in 1..--frames ({args.frames}), got {args.need}")
    cameras = [c for c in args.cameras.split(",") if c] or names("cameras")
    pads = [p for p in args.pads.split(",") if p] or names("pads")
    for kind, asked in (("cameras", cameras), ("pads", pads)):
        unknown = sorted(set(asked) - set(names(kind)))
        if unknown:
            ap.error(f"--{kind}: no config/{kind}/<name>.yaml for {', '.join(unknown)} (shipped: {', '.join(names(kind))})")
    cv2.setNumThreads(1)  # one core: the detector and the renderer in this thread
    t0 = time.perf_counter()
    rows = [measure(c, p, cond, args.seed, args.frames, args.need) for c in cameras for p in pads for cond in CONDITIONS]
    wall = time.perf_counter() - t0
    print(f"# pad_visibility: seed {args.seed}, {args.need} of {args.frames} frames per height, "
          f"{sum(r['frames_rendered'] for r in rows)} frames in {wall:.0f} s")
    print("# heights: the CG above the deck (the camera is 0.09 m lower on every shipped camera); "
          "'h / tags' = height m / tag ids the pose used")
    print("# highest = acquired by the search (no prediction); lowest = still measured while tracking; "
          "gaps = coarse heights in between missed while tracking")
    print("# centred: level, CG over the landing point; offset: CG 0.3 m off it, pitched 10 deg away")
    print("| camera | pad | highest, centred | lowest, centred | highest, offset | lowest, offset | gaps (centred; offset) |")
    print("|---|---|---:|---:|---:|---:|---|")
    by = {(r["camera"], r["pad"], r["condition"]): r for r in rows}
    for c in cameras:
        for p in pads:
            a, b = by[(c, p, "centred")], by[(c, p, "offset")]
            g = "; ".join(",".join(f"{h:g}" for h in r["gaps_cg_m"]) or "none" for r in (a, b))
            print(f"| {c} | {p} | {_fmt(a, 'highest')} | {_fmt(a, 'lowest')} | {_fmt(b, 'highest')} "
                  f"| {_fmt(b, 'lowest')} | {g} |")
    if args.json:
        print(json.dumps({"seed": args.seed, "frames": args.frames, "need": args.need, "rows": rows}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
