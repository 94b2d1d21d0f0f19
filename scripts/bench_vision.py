#!/usr/bin/env python3
"""Vision benchmark on sitl-rendered frames with ground truth (issue 4, "Must show").

Sections (each prints a table):
  1. accuracy vs range (0.5-20 m), tilts to 30 deg, pinhole (ueye752) and fisheye (fisheye752),
     default pad: detection rate, horizontal error p50/p95 as % of height, height error, pad yaw error;
     the attitude used is the one at the capture instant.
  2. synchronisation: a tracking flight with realistic rates and delay (attitude 50 Hz, camera 20 Hz,
     capture-to-delivery 50 +- 5 ms, 5 ms processing): P_r error with the attitude history
     (slerp at t_capture) vs with the latest attitude received (the thesis's problem, 4.2.3).
  3. throughput on ONE core (process pinned, 1 detector thread): frames/s and latency p50/p99 of
     detection + pose at 752x480 and 1280x800, full frame vs windowed, precland vs OpenCV's
     ArucoDetector with DICT_APRILTAG_36h11 (baseline, same frames, same run); renderer frames/s.
  4. false detections in N rendered frames without a pad.

Usage: bench_vision.py [--quick] [--json] [--seed N]
--json ends the output with ONE JSON line of the headline figures.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # this tree's packages, not an installed copy's

from estimation.attitude_history import AttitudeHistory  # noqa: E402
from estimation.measurements import PadObservation  # noqa: E402
from harness.vision_rig import VisionRig  # noqa: E402
from sitl.camera import CameraMotion, CameraSim, load_camera_config  # noqa: E402
from sitl.camera.geometry import R_q_c_of, true_p_rel_q0, true_R_q0_m  # noqa: E402
from vision import Frame, PadTracker, TrackerConfig  # noqa: E402
from vision.pad_layout import tag_corners_m  # noqa: E402

RANGES_M = (0.5, 1.0, 2.0, 3.0, 5.0, 8.0, 10.0, 15.0, 20.0)


def pin_one_core() -> str:
    cv2.setNumThreads(1)
    try:
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
        return f"pinned to CPU {sorted(os.sched_getaffinity(0))[0]}"
    except (AttributeError, OSError):
        return "not pinned (no sched_setaffinity)"


def pct(a, q):
    return float(np.percentile(a, q)) if len(a) else float("nan")


def random_attitude(rng: np.random.Generator, max_tilt_deg: float) -> Rotation:
    tilt = math.radians(max_tilt_deg) * math.sqrt(rng.uniform())  # uniform over the tilt disc
    az = rng.uniform(-math.pi, math.pi)
    return Rotation.from_euler("z", rng.uniform(-math.pi, math.pi)) * Rotation.from_rotvec(
        tilt * np.array([math.cos(az), math.sin(az), 0.0]))


def tags_in_view(camera, R_e_c, p_e_c, layout, R_e_m, p_e_m) -> bool:
    for tag in layout.tags:
        p_c = R_e_c.inv().apply(R_e_m.apply(tag_corners_m(tag)) + p_e_m - p_e_c)
        uv = camera.project(p_c)
        if np.all(camera.in_image(uv, margin_px=2.0)) and np.all(p_c[:, 2] > 0):
            return True
    return False


def pose_sample(rng, h, max_tilt, cam_cfg):
    """A vehicle pose h m above the pad, tilted, placed so the pad is near the image centre."""
    R_e_q = random_attitude(rng, max_tilt)
    lever_e = R_e_q.apply(cam_cfg.t_q_c_m)
    hc = h + lever_e[2]  # camera height
    axis_e = (R_e_q * R_q_c_of(cam_cfg)).apply([0.0, 0.0, 1.0])
    # optical axis through the pad, then a random horizontal offset of ~15 % of the height
    p_e_c = -axis_e * hc / max(-axis_e[2], 0.2) + np.array([*rng.normal(0.0, 0.15 * h, 2), 0.0])
    p_e_q = p_e_c - lever_e
    return R_e_q, p_e_q


# ------------------------------------------------------------------------------------------------
def accuracy(cam_name: str, n: int, seed: int, pad: str = "default", ranges=RANGES_M):
    rig = VisionRig.build(cam_name, pad, np.random.default_rng(seed))
    cam_cfg, sim, camera, ext, layout = rig.cam_cfg, rig.sim, rig.camera, rig.ext, rig.layout
    rng = np.random.default_rng(seed + 1)
    rows, all_h = [], []
    for h in ranges:
        trk = rig.tracker()
        search = rig.tracker(TrackerConfig(search_on_window_miss=False))
        e_h, e_z, e_yaw, visible, found, found_search = [], [], [], 0, 0, 0
        for k in range(n):
            R_e_q, p_e_q = pose_sample(rng, h, 30.0, cam_cfg)
            R_e_m = Rotation.from_euler("z", rng.uniform(-math.pi, math.pi))
            p_e_m = np.zeros(3)
            R_e_c, p_e_c = rig.camera_pose(R_e_q, p_e_q)
            if not tags_in_view(camera, R_e_c, p_e_c, layout, R_e_m, p_e_m):
                continue
            visible += 1
            motion = CameraMotion.from_body(R_e_q, rng.normal(0, 0.5, 3), rng.normal(0, 0.5, 3), ext.R_q_c)
            img = sim.render(R_e_c, p_e_c, R_e_m, p_e_m, t_s=0.0, motion=motion)
            truth = true_p_rel_q0(R_e_q, p_e_q, p_e_m)
            pred = truth + rng.normal(0.0, 0.05 + 0.02 * h, 3)  # a relative estimator's prediction
            obs = trk.process(Frame(k, 0.0, img), R_e_q, pred)
            found_search += isinstance(search.process(Frame(k, 0.0, img), R_e_q, None), PadObservation)
            if isinstance(obs, PadObservation):
                found += 1
                e = obs.p_rel_q0_m - truth
                e_h.append(100.0 * math.hypot(e[0], e[1]) / h)
                e_z.append(abs(e[2]))
                Rt = true_R_q0_m(R_e_q, R_e_m)
                d = (Rt.inv() * obs.R_q0_m).as_euler("ZYX")[0]
                e_yaw.append(abs(math.degrees(d)))
        all_h += e_h
        rows.append((h, visible, found / max(visible, 1), found_search / max(visible, 1), pct(e_h, 50), pct(e_h, 95),
                     pct(e_z, 50), pct(e_z, 95), pct(e_yaw, 50), pct(e_yaw, 95)))
    return rows, all_h


def print_accuracy(cam_name, rows):
    print(f"\n## 1. accuracy, {cam_name}, default pad, tilt <= 30 deg, body rates ~0.5 rad/s, 2 ms exposure")
    print("| range m | frames (pad in view) | det. rate track | det. rate search only | horiz p50 %h | horiz p95 %h "
          "| height err p50 m | p95 m | yaw err p50 deg | p95 deg |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        print("| %.1f | %d | %.2f | %.2f | %.3f | %.3f | %.4f | %.4f | %.2f | %.2f |" % r)


# ------------------------------------------------------------------------------------------------
def synchronisation(n_frames: int, seed: int, h: float = 6.0):
    """Aggressive tracking: attitude oscillates (peak rates ~1.3 rad/s) while the pad moves."""
    rig = VisionRig.build("ueye752", "default", np.random.default_rng(seed), delay_s=0.05, delay_jitter_s=0.005)
    sim = rig.sim
    rng = np.random.default_rng(seed + 7)
    att_rate, cam_rate, link_s, proc_s = 50.0, 20.0, 0.005, 0.005

    def att(t):
        roll = math.radians(15.0) * math.sin(2 * math.pi * 0.8 * t)
        pitch = math.radians(10.0) * math.sin(2 * math.pi * 0.5 * t + 1.0)
        return Rotation.from_euler("z", 0.3 + 0.1 * t) * Rotation.from_euler("yx", [pitch, roll])

    def omega_q(t, dt=1e-3):
        return ((att(t).inv() * att(t + dt)).as_rotvec()) / dt

    pad_v = np.array([1.0, 0.3, 0.0])
    trk_hist = rig.tracker()
    trk_last = rig.tracker()
    hist = AttitudeHistory(capacity=512)
    samples = [(k / att_rate, att(k / att_rate)) for k in range(int((n_frames / cam_rate + 1.0) * att_rate))]
    err_hist, err_last, att_err_last = [], [], []
    si = 0
    for k in range(n_frames):
        t_cap = 0.5 + k / cam_rate
        t_proc = t_cap + sim.sample_delay_s() + proc_s
        while si < len(samples) and samples[si][0] + link_s <= t_proc:  # received by processing time
            hist.add_rotation(*samples[si])
            si += 1
        R_true = att(t_cap)
        p_e_m = pad_v * t_cap
        p_e_q = p_e_m + np.array([0.4 * math.sin(t_cap), 0.3 * math.cos(0.7 * t_cap), h])
        img = rig.render_body(R_true, p_e_q, Rotation.identity(), p_e_m, t_s=t_cap, omega_q_radps=omega_q(t_cap))
        truth = true_p_rel_q0(R_true, p_e_q, p_e_m)
        pred = truth + rng.normal(0.0, 0.15, 3)
        R_at = hist.at(t_cap)
        R_latest = hist.latest()[1]  # what a naive pipeline would use
        a = trk_hist.process(Frame(k, t_cap, img), R_at, pred)
        b = trk_last.process(Frame(k, t_cap, img), R_latest, pred)
        if isinstance(a, PadObservation):
            err_hist.append(100.0 * np.hypot(*(a.p_rel_q0_m - truth)[:2]) / h)
        if isinstance(b, PadObservation):
            err_last.append(100.0 * np.hypot(*(b.p_rel_q0_m - truth)[:2]) / h)
            att_err_last.append(math.degrees((R_latest.inv() * R_true).magnitude()))
    return err_hist, err_last, att_err_last, hist.stats


# ------------------------------------------------------------------------------------------------
def make_frames(cam_name: str, n: int, seed: int):
    rig = VisionRig.build(cam_name, "default", np.random.default_rng(seed))
    cam_cfg, sim, camera, ext, layout = rig.cam_cfg, rig.sim, rig.camera, rig.ext, rig.layout
    rng = np.random.default_rng(seed + 3)
    frames = []
    while len(frames) < n:
        h = float(np.exp(rng.uniform(np.log(1.0), np.log(20.0))))
        R_e_q, p_e_q = pose_sample(rng, h, 20.0, cam_cfg)
        R_e_c, p_e_c = rig.camera_pose(R_e_q, p_e_q)
        if not tags_in_view(camera, R_e_c, p_e_c, layout, Rotation.identity(), np.zeros(3)):
            continue
        img = sim.render(R_e_c, p_e_c, Rotation.identity(), np.zeros(3), t_s=0.0)
        truth = true_p_rel_q0(R_e_q, p_e_q, np.zeros(3))
        frames.append((img, R_e_q, truth + rng.normal(0.0, 0.05 + 0.02 * h, 3)))
    return frames, camera, ext, layout


def time_precland(frames, camera, ext, layout, windowed: bool, reps: int):
    trk = PadTracker(camera, layout, None, ext.R_q_c, ext.p_q_c_m)
    lat, ok = [], 0
    for _ in range(reps):
        for k, (img, R, pred) in enumerate(frames):
            f = Frame(k, 0.0, img)
            t0, c0 = time.perf_counter(), time.thread_time()
            obs = trk.process(f, R, pred if windowed else None)
            lat.append((time.thread_time() - c0, time.perf_counter() - t0))
            ok += isinstance(obs, PadObservation)
    return lat, ok / (reps * len(frames)), trk.stats


def time_opencv(frames, camera, layout, reps: int):
    det = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11),
                                  cv2.aruco.DetectorParameters())
    lat, ok = [], 0
    for _ in range(reps):
        for img, _, _ in frames:
            t0, c0 = time.perf_counter(), time.thread_time()
            corners, ids, _ = det.detectMarkers(img)
            found = False
            if ids is not None:
                for c, i in zip(corners, ids.ravel()):
                    tag = layout.tag(int(i))
                    if tag is None:
                        continue
                    h = tag.size_m / 2
                    obj = np.array([[-h, h, 0], [h, h, 0], [h, -h, 0], [-h, -h, 0]], float)
                    norm = camera.undistort_points(c.reshape(4, 2))
                    good, _, _ = cv2.solvePnP(obj, norm, np.eye(3), None, flags=cv2.SOLVEPNP_IPPE_SQUARE)
                    found = found or bool(good)
            lat.append((time.thread_time() - c0, time.perf_counter() - t0))
            ok += found
    return lat, ok / (reps * len(frames))


def render_speed(cam_name: str, n: int, seed: int) -> float:
    cam_cfg = load_camera_config(cam_name)
    sim = CameraSim(cam_cfg, "default", np.random.default_rng(seed))
    rng = np.random.default_rng(seed)
    poses = [pose_sample(rng, float(rng.uniform(0.5, 20.0)), 30.0, cam_cfg) for _ in range(n)]
    c0 = time.thread_time()
    for R_e_q, p_e_q in poses:
        sim.render_from_body(R_e_q, p_e_q, Rotation.identity(), np.zeros(3), t_s=0.0,
                             motion=CameraMotion(np.array([0.3, 0.2, 0.1]), np.array([0.5, 0.0, 0.0])))
    return n / (time.thread_time() - c0)


# ------------------------------------------------------------------------------------------------
def false_detections(n: int, seed: int):
    rig = VisionRig.build("ueye752", "default", np.random.default_rng(seed + 100))
    sim, trk = rig.sim, rig.tracker()
    rng = np.random.default_rng(seed + 101)
    far = np.array([1e5, 1e5, 0.0])
    obs_count, raw_tags = 0, 0
    for k in range(n):
        R = random_attitude(rng, 30.0)
        p = np.array([*rng.uniform(-500, 500, 2), float(np.exp(rng.uniform(np.log(0.5), np.log(25.0))))])
        img = sim.render_from_body(R, p, Rotation.identity(), far, t_s=0.0)
        pred = None if k % 2 else np.array([*rng.normal(0, 2, 2), -p[2]])  # half search, half windowed
        obs_count += isinstance(trk.process(Frame(k, 0.0, img), R, pred), PadObservation)
        raw_tags += len(trk.last_detections)
    return obs_count, raw_tags


def summarize(lat):
    """(fps, p50 ms, p99 ms) from CPU time of the calling thread, and the same from wall time.

    CPU time is the headline: this machine is shared (other jobs make wall time 2-4x worse and
    noisy), and with threads=1 the detector and OpenCV run in the calling thread."""
    a = np.asarray(lat) * 1e3
    cpu, wall = a[:, 0], a[:, 1]
    f = lambda x: (1e3 / x.mean(), float(np.percentile(x, 50)), float(np.percentile(x, 99)))
    return f(cpu), f(wall)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="few frames (for tests)")
    ap.add_argument("--json", action="store_true", help="end with one JSON line of headline figures")
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args(argv)
    n_acc = 4 if args.quick else 60
    ranges = (0.5, 2.0, 5.0, 10.0, 20.0) if args.quick else RANGES_M
    n_sync = 20 if args.quick else 200
    n_tp = 12 if args.quick else 120
    reps = 1 if args.quick else 3
    n_false = 30 if args.quick else 1000
    pin = pin_one_core()
    print(f"# bench_vision ({'quick' if args.quick else 'full'}), seed {args.seed}, {pin}, 1 detector thread")

    out: dict[str, float | int | str] = {}
    pooled = []
    for cam in ("ueye752", "fisheye752"):
        rows, hs = accuracy(cam, n_acc, args.seed, ranges=ranges)
        print_accuracy(cam, rows)
        pooled += hs
        out[f"horiz_err_p95_pct_{cam}"] = round(pct(hs, 95), 4)
        out[f"detection_rate_{cam}_20m"] = round(rows[-1][2], 3)
        out[f"detection_rate_{cam}_0.5m"] = round(rows[0][2], 3)
    out["horiz_err_p95_pct"] = round(pct(pooled, 95), 4)

    eh, el, ael, hstats = synchronisation(n_sync, args.seed)
    print("\n## 2. synchronisation: ueye752 at 6 m, roll 15 deg @0.8 Hz + pitch 10 deg @0.5 Hz, pad moving 1 m/s;")
    print("##    attitude 50 Hz (+5 ms link), camera 20 Hz, delay 50 +- 5 ms, processing 5 ms")
    print("| attitude used | frames measured | horiz p50 %h | horiz p95 %h |")
    print("|---|---:|---:|---:|")
    print(f"| history, slerp at t_capture | {len(eh)} | {pct(eh, 50):.3f} | {pct(eh, 95):.3f} |")
    print(f"| latest received (naive) | {len(el)} | {pct(el, 50):.3f} | {pct(el, 95):.3f} |")
    print(f"(latest attitude was off by p50 {pct(ael, 50):.2f} deg, p95 {pct(ael, 95):.2f} deg; history misses: "
          f"too old {hstats.miss_too_old}, too new {hstats.miss_too_new})")
    out["horiz_err_p95_pct_history_sync"] = round(pct(eh, 95), 4)
    out["horiz_err_p95_pct_latest_attitude"] = round(pct(el, 95), 4)

    print("\n## 3. throughput, one core, detection + pose per frame (frames at 1-20 m, pad in view)")
    print("| resolution | pipeline | frames/s (CPU) | p50 ms (CPU) | p99 ms (CPU) | frames/s (wall) | p50 ms (wall) "
          "| p99 ms (wall) | detection rate |")
    print("|---|---|---:|---:|---:|---:|---:|---:|---:|")
    for cam, tag in (("ueye752", "752"), ("hd1280", "1280")):
        frames, camera, ext, layout = make_frames(cam, n_tp, args.seed + 5)
        for windowed in (False, True):
            lat, rate, st = time_precland(frames, camera, ext, layout, windowed, reps)
            (fps, p50, p99), (wfps, wp50, wp99) = summarize(lat)
            name = "windowed" if windowed else "full"
            print(f"| {camera.width_px}x{camera.height_px} | precland {name} | {fps:.0f} | {p50:.2f} | {p99:.2f} "
                  f"| {wfps:.0f} | {wp50:.2f} | {wp99:.2f} | {rate:.2f} |")
            out[f"{name}_{tag}_fps"] = round(fps, 1)
            out[f"{name}_{tag}_p50_ms"] = round(p50, 3)
            out[f"{name}_{tag}_p99_ms"] = round(p99, 3)
            out[f"{name}_{tag}_wall_fps"] = round(wfps, 1)
            out[f"{name}_{tag}_wall_p99_ms"] = round(wp99, 3)
            out[f"{name}_{tag}_detection_rate"] = round(rate, 3)
        lat, rate = time_opencv(frames, camera, layout, reps)
        (fps, p50, p99), (wfps, wp50, wp99) = summarize(lat)
        print(f"| {camera.width_px}x{camera.height_px} | OpenCV ArucoDetector full | {fps:.0f} | {p50:.2f} | {p99:.2f} "
              f"| {wfps:.0f} | {wp50:.2f} | {wp99:.2f} | {rate:.2f} |")
        out[f"baseline_opencv_full_{tag}_fps"] = round(fps, 1)
        out[f"baseline_opencv_full_{tag}_p99_ms"] = round(p99, 3)
        out[f"baseline_opencv_full_{tag}_wall_fps"] = round(wfps, 1)
        out[f"baseline_opencv_full_{tag}_detection_rate"] = round(rate, 3)
    for cam, tag in (("ueye752", "752"), ("hd1280", "1280")):
        r = render_speed(cam, 15 if args.quick else 300, args.seed)
        print(f"renderer {cam}: {r:.0f} frames/s (CPU time, with motion blur)")
        out[f"render_{tag}_fps"] = round(r, 1)

    obs_count, raw = false_detections(n_false, args.seed)
    print(f"\n## 4. false detections: {obs_count} pad observations in {n_false} rendered frames without a pad "
          f"({raw} raw tag36h11 decodes of any id)")
    out["false_detections"] = obs_count
    out["false_detection_frames"] = n_false
    out["mode"] = "quick" if args.quick else "full"
    if args.json:
        print(json.dumps(out, sort_keys=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
