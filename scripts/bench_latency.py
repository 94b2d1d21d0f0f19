#!/usr/bin/env python3
"""Latency from frame capture to the setpoint that used it, and the companion's CPU use.

Two ways to measure (``--mode``):

``pipeline`` (default)
    The daemon's own camera path in one process, in real time: the
    companion's ``CameraWorker`` thread (AprilTag detection + pose off the
    loop) hands each result to an asyncio loop with ``call_soon_threadsafe``,
    where a real ``guidance.lander.Lander`` (tracking the pad) is stepped at
    the control rate (50 Hz default), exactly as ``companion.daemon`` does.
    Frames are 752x480 (config/cameras/ueye752), rendered beforehand by the
    sitl camera (rendering is the simulator's cost, not the companion's) and
    released at the camera rate (30 Hz default); a frame's capture instant
    is the moment the source releases it.  CPU is this process's
    ``os.times()`` (user + system) over the measuring window, as % of one
    core: the camera + detection + core, without the MAVLink traffic.

``demo``
    The real thing: ``python -m sitl`` (rendering the camera, PX4 flavour) and
    ``python -m companion`` as separate processes on free loopback ports,
    ``scripts/gcs land``, then the landing.  The companion's CPU is read from
    /proc/PID/stat between the accepted land command and touchdown (or the
    timeout); the latencies come from its flight record, as in ``record``.
    Needs sitl's camera extension (``--camera-port``).

``record``
    A flight record written by the daemon (``record_dir`` in its config):
    for each detection the record holds its capture time and the first
    ``setpoint`` line after it, both on the daemon's clock.  Gives the latency
    the daemon really had during that landing (``--record DIR``).  CPU comes
    from ``--pid`` (a running daemon, sampled via /proc for ``--duration``) if given.

Three latencies per frame (ms):
  detect   capture -> detection result ready in the worker thread
  deliver  capture -> result fed to the landing core on the event loop
  setpoint capture -> the end of the first control step after it (the setpoint that used it)

``setpoint`` includes the wait for the next control tick (up to one period,
20 ms at 50 Hz), so its p99 is bounded below by the period.

``--json`` ends the output with one JSON line:
``latency_p50_ms``, ``latency_p99_ms`` (capture -> setpoint), ``cpu_pct_one_core``,
plus the detect / deliver percentiles, counts and settings.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import os
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402


# ------------------------------------------------------------------ statistics
def percentile(xs: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(xs, dtype=float), q)) if xs else float("nan")


@dataclass
class Samples:
    detect_ms: list[float] = field(default_factory=list)
    deliver_ms: list[float] = field(default_factory=list)
    setpoint_ms: list[float] = field(default_factory=list)
    isolated_ms: list[float] = field(default_factory=list)  # detector alone, sequential, no real-time load
    isolated_cpu_ms: list[float] = field(default_factory=list)  # ... its CPU time (thread_time)
    frames: int = 0
    detections: int = 0


def cpu_seconds_self() -> float:
    t = os.times()
    return t.user + t.system


def cpu_seconds_pid(pid: int) -> float:
    """utime + stime of a process from /proc/PID/stat (seconds)."""
    with open(f"/proc/{pid}/stat") as f:
        data = f.read()
    # the command name (field 2) may hold spaces: split after its closing parenthesis
    rest = data[data.rindex(")") + 2 :].split()
    utime, stime = int(rest[11]), int(rest[12])
    return (utime + stime) / os.sysconf("SC_CLK_TCK")


# ------------------------------------------------------------------ pipeline mode
class _ReplaySource:
    """Pre-rendered frames released at the camera rate; the capture instant is the release."""

    def __init__(self, images: list[np.ndarray], rate_hz: float, clock) -> None:
        self.images = images
        self.period = 1.0 / rate_hz
        self.clock = clock
        self.i = 0
        self.t_next = clock() + self.period

    def read(self, timeout_s: float = 0.5):
        from vision import Frame

        wait = self.t_next - self.clock()
        if wait > timeout_s:
            time.sleep(timeout_s)
            return None
        if wait > 0:
            time.sleep(wait)
        t_cap = self.clock()
        self.t_next += self.period
        if self.t_next < t_cap:  # fell behind (detection slower than the frame rate): drop, like a camera
            self.t_next = t_cap + self.period
        img = self.images[self.i % len(self.images)]
        self.i += 1
        return Frame(frame_id=self.i, t_capture_s=t_cap, image=img)

    def close(self) -> None:
        pass


def _render_frames(n: int, height_m: float, seed: int) -> tuple[list[np.ndarray], Any, Any]:
    import vision
    from sitl.camera import CameraSim

    model, extr = vision.load_camera("ueye752")
    rng = np.random.default_rng(seed)
    sim = CameraSim("ueye752", "default", rng)
    R_q_c = extr.R_q_c if isinstance(extr.R_q_c, Rotation) else Rotation.from_matrix(extr.R_q_c)
    images = []
    for k in range(n):
        # hovering over the pad with small attitude / position wander, as in tracking
        R_e_q = Rotation.from_euler("ZYX", [0.4, 0.03 * math.sin(0.3 * k), 0.03 * math.cos(0.2 * k)])
        p_e_q = np.array([0.3 * math.sin(0.1 * k), 0.2 * math.cos(0.13 * k), height_m])
        R_e_c = R_e_q * R_q_c
        p_e_c = p_e_q + R_e_q.apply(extr.p_q_c_m)
        img = sim.render(R_e_c, p_e_c, Rotation.identity(), np.zeros(3), t_s=k / 30.0)
        images.append(img)
    return images, model, extr


def run_pipeline(duration_s: float, camera_hz: float, control_hz: float, height_m: float, seed: int,
                 warmup_s: float = 1.0, n_frames: int = 45) -> tuple[Samples, float, dict[str, Any]]:
    import vision
    from companion.camera_worker import CameraWorker
    from estimation.measurements import (
        AttitudeSample,
        ImuSample,
        PadObservation,
        TargetGpsSample,
        VehicleNavSample,
    )
    from guidance.lander import Lander

    images, model, extr = _render_frames(n_frames, height_m, seed)
    layout = vision.load_pad_layout("default")
    tracker = vision.PadTracker(model, layout, None, extr.R_q_c, extr.p_q_c_m)
    clock = time.monotonic
    core = Lander(autopilot="px4")
    lock = threading.Lock()
    s = Samples()
    # the detector alone, one frame after another on an idle loop (full-frame search): its intrinsic cost
    R_level = Rotation.from_euler("z", 0.4)
    for k, img in enumerate(images * 2):
        t0, c0 = time.perf_counter(), time.thread_time()
        tracker.process(vision.Frame(k, float(k), img), R_level, None)
        s.isolated_ms.append((time.perf_counter() - t0) * 1e3)
        s.isolated_cpu_ms.append((time.thread_time() - c0) * 1e3)  # CPU only: what load cannot inflate
    tracker = vision.PadTracker(model, layout, None, extr.R_q_c, extr.p_q_c_m)
    pending: list[tuple[float, float]] = []  # (t_capture, t_delivered) not yet used by a step
    measuring = [False]
    info: dict[str, Any] = {}

    async def main() -> float:
        loop = asyncio.get_running_loop()
        t0 = clock()
        rng = np.random.default_rng(seed)

        def feed(t: float) -> None:
            R = Rotation.from_euler("ZYX", [0.4, rng.normal(0, 0.01), rng.normal(0, 0.01)])
            core.on_attitude(AttitudeSample(t, R, np.zeros(3)))
            core.on_imu(ImuSample(t, np.array([0.0, 0.0, 9.81]), np.zeros(3)))

        def on_detection(result: Any) -> None:
            t = clock()
            with lock:
                core.on_frame_detections(result)
            if measuring[0]:
                s.frames += 1
                if isinstance(result, PadObservation):
                    s.detections += 1
                    s.deliver_ms.append((t - result.t_capture_s) * 1e3)
                    pending.append((result.t_capture_s, t))

        def deliver(result: Any, frame: Any, t_done: float) -> None:
            if measuring[0] and type(result).__name__ == "PadObservation":
                s.detect_ms.append((t_done - frame.t_capture_s) * 1e3)
            loop.call_soon_threadsafe(on_detection, result)

        # inputs the core needs before it tracks: attitude history, IMU, nav, target GPS
        for k in range(60):
            t = clock() - 0.6 + k * 0.01
            feed(t)
        now = clock()
        core.on_nav(VehicleNavSample(now, np.array([0.0, 0.0, height_m]), np.zeros(3)))
        core.on_target_gps(TargetGpsSample(now, np.zeros(3), np.zeros(3)))

        worker = CameraWorker(lambda: _ReplaySource(images, camera_hz, clock), lambda: tracker, lambda: core, lock,
                              deliver, clock=clock)
        worker.start()
        period = 1.0 / control_hz
        started = False
        t_next = clock()
        cpu0 = wall0 = None
        steps = 0
        try:
            while True:
                t_next += period
                await asyncio.sleep(max(0.0, t_next - clock()))
                t = clock()
                with lock:
                    feed(t)
                    if int((t - t0) / 0.1) != int((t - period - t0) / 0.1):
                        core.on_nav(VehicleNavSample(t, np.array([0.0, 0.0, height_m]), np.zeros(3)))
                        core.on_target_gps(TargetGpsSample(t, np.zeros(3), np.zeros(3)))
                    if not started and t - t0 > 0.3:
                        ok, why = core.start(t)
                        started = True
                        info["start"] = [ok, why]
                    core.step(t)
                t_after = clock()
                if measuring[0]:
                    steps += 1
                    for t_cap, _t_del in pending:
                        s.setpoint_ms.append((t_after - t_cap) * 1e3)
                    pending.clear()
                if not measuring[0] and t - t0 >= warmup_s:
                    measuring[0] = True
                    cpu0, wall0 = cpu_seconds_self(), clock()
                if measuring[0] and clock() - wall0 >= duration_s:
                    break
        finally:
            worker.stop()
        cpu = cpu_seconds_self() - cpu0
        wall = clock() - wall0
        info["phase"] = core.phase.value
        info["steps"] = steps
        info["worker"] = {"frames": worker.stats.frames, "detections": worker.stats.detections,
                          "dropped": worker.stats.dropped}
        return 100.0 * cpu / wall

    cpu_pct = asyncio.run(main())
    return s, cpu_pct, info



# ------------------------------------------------------------------ priority
NICE = -5  # as the systemd unit and the demo run it: ahead of batch work on a shared machine


def _raise_priority() -> None:
    """preexec for the real-time processes (and this one in pipeline mode); ignored where not permitted."""
    try:
        os.nice(NICE)
    except OSError:
        pass


# ------------------------------------------------------------------ demo mode
def _free_port(kind: int) -> int:
    import socket

    s = socket.socket(socket.AF_INET, kind)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def run_demo(scenario: str, seed: int, timeout_s: float, workdir: Path,
             companion_config: str = "bench-px4-ueye752.yaml") -> tuple[Samples, float | None, dict[str, Any]]:
    import socket
    import subprocess

    repo = Path(__file__).resolve().parents[1]
    py = sys.executable
    help_text = subprocess.run([py, "-m", "sitl", "--help"], cwd=repo, capture_output=True, text=True, timeout=60).stdout
    if "--camera-port" not in help_text:
        raise RuntimeError("python -m sitl has no --camera-port (the camera extension is missing): use --mode pipeline")
    api, gcs, cam = _free_port(socket.SOCK_DGRAM), _free_port(socket.SOCK_DGRAM), _free_port(socket.SOCK_STREAM)
    records = workdir / "records"
    sitl_cmd = [py, "-m", "sitl", "--flavour", "px4", "--scenario", scenario, "--seed", str(seed),
                "--api-port", str(api), "--gcs-port", str(gcs), "--api-local-port", "0", "--gcs-local-port", "0",
                "--camera-port", str(cam), "--no-console"]
    comp_cmd = [py, "-m", "companion", "--config", str(repo / "config" / companion_config),
                "--autopilot-url", f"udpin://127.0.0.1:{api}", "--camera", f"sitl://127.0.0.1:{cam}",
                "--record-dir", str(records)]
    info: dict[str, Any] = {"scenario": scenario, "seed": seed}
    procs: list[subprocess.Popen] = []
    touchdown: list[str] = []
    try:
        sitl = subprocess.Popen(sitl_cmd, cwd=repo, stdout=subprocess.PIPE, stderr=open(workdir / "sitl.err", "w"),
                                stdin=subprocess.DEVNULL, text=True, preexec_fn=_raise_priority)
        procs.append(sitl)

        def read_stdout() -> None:
            for line in sitl.stdout:  # type: ignore[union-attr]
                if line.startswith("TOUCHDOWN"):
                    touchdown.append(line.strip())

        threading.Thread(target=read_stdout, daemon=True).start()
        time.sleep(1.0)
        comp = subprocess.Popen(comp_cmd, cwd=repo, stdout=subprocess.DEVNULL, stderr=open(workdir / "companion.err", "w"),
                                stdin=subprocess.DEVNULL, preexec_fn=_raise_priority)
        procs.append(comp)
        # scripts/gcs land --wait: retried while refused ("timesync not converged" right after start-up);
        # the accepted run follows the landing to its final ACK while the companion's CPU is sampled.
        t_end = time.monotonic() + 60.0
        gcs_cmd = [py, str(repo / "scripts" / "gcs"), "land", "--url", f"udpin://127.0.0.1:{gcs}", "--timeout", "5",
                   "--wait", str(timeout_s)]
        c0 = w0 = c1 = w1 = None
        while time.monotonic() < t_end:
            g = subprocess.Popen(gcs_cmd, cwd=repo, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
            procs.append(g)
            c0, w0 = cpu_seconds_pid(comp.pid), time.monotonic()
            c1, w1 = c0, w0
            while g.poll() is None:
                time.sleep(0.25)
                try:
                    c1, w1 = cpu_seconds_pid(comp.pid), time.monotonic()
                except OSError:
                    break
            out = g.stdout.read() if g.stdout else ""
            info["gcs"] = out.strip().splitlines()[-4:]
            info["gcs_exit"] = g.wait(timeout=10)
            if "IN_PROGRESS" in out or "ACCEPTED" in out:
                break
            c0 = None
            time.sleep(1.0)
        if c0 is None:
            raise RuntimeError(f"landing not accepted: {info.get('gcs')}")
        time.sleep(1.0)  # sitl prints TOUCHDOWN just after the daemon's final ACK
        cpu = 100.0 * (c1 - c0) / (w1 - w0) if w1 > w0 else None
        info["landing_s"] = round(w1 - w0, 2)
        info["touchdown"] = json.loads(touchdown[0].split(" ", 1)[1]) if touchdown else None
    finally:
        for p in reversed(procs):
            if p.poll() is None:
                p.terminate()
        for p in reversed(procs):
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout=10)
    recs = sorted(records.glob("landing-*")) if records.exists() else []
    s = Samples()
    for r in recs:
        part = from_record(r)
        s.deliver_ms += part.deliver_ms
        s.setpoint_ms += part.setpoint_ms
        s.frames += part.frames
        s.detections += part.detections
    info["records"] = [str(r) for r in recs]
    return s, cpu, info

# ------------------------------------------------------------------ record mode
def from_record(record: str | Path, stepping_gap_s: float = 0.1) -> Samples:
    """Latencies from a daemon flight record.

    A detection is "used" by the first ``setpoint`` line after it.  Only
    detections that arrive while the core is being stepped count (the last
    setpoint is at most ``stepping_gap_s`` old): before a landing starts and
    after it ends no setpoint uses them, and pairing them with the next
    landing's first step would measure the pilot's wait, not the pipeline.
    """
    from companion.flight_record import read_events

    s = Samples()
    pending: list[float] = []
    last_sp: float | None = None
    for ev in read_events(record):
        k = ev.get("kind")
        if k == "detection":
            s.frames += 1
            if ev.get("type") == "PadObservation":
                s.detections += 1
                t_cap = float(ev["data"]["t_capture_s"])
                t = float(ev["t"])
                s.deliver_ms.append((t - t_cap) * 1e3)
                if last_sp is not None and t - last_sp <= stepping_gap_s:
                    pending.append(t_cap)
        elif k == "setpoint":
            last_sp = float(ev["t"])
            for t_cap in pending:
                s.setpoint_ms.append((last_sp - t_cap) * 1e3)
            pending.clear()
        elif k == "command" and ev.get("cmd") == "abort":
            pass  # the core keeps being stepped while it climbs / holds: still a pipeline latency
    return s


def sample_pid_cpu(pid: int, duration_s: float) -> float:
    c0, w0 = cpu_seconds_pid(pid), time.monotonic()
    time.sleep(duration_s)
    return 100.0 * (cpu_seconds_pid(pid) - c0) / (time.monotonic() - w0)


# ------------------------------------------------------------------ output
def table(s: Samples, cpu_pct: float | None, *, control_hz: float = 50.0, live: bool = True) -> str:
    """The printed table. ``live`` = measured now on this machine (the load average describes the
    measurement); False for ``--mode record`` (today's load says nothing about the recorded flight)."""
    rows = [("detect", s.detect_ms), ("deliver", s.deliver_ms), ("setpoint", s.setpoint_ms)]
    if s.isolated_ms:
        rows.insert(0, ("(detector)", s.isolated_ms))
        rows.insert(1, ("(det. CPU)", s.isolated_cpu_ms))
    out = [f"{'capture ->':<12}{'n':>6}{'p50 ms':>10}{'p90 ms':>10}{'p99 ms':>10}{'max ms':>10}"]
    for name, xs in rows:
        if not xs:
            out.append(f"{name:<12}{0:>6}{'-':>10}{'-':>10}{'-':>10}{'-':>10}")
            continue
        out.append(f"{name:<12}{len(xs):>6}{percentile(xs, 50):>10.2f}{percentile(xs, 90):>10.2f}"
                   f"{percentile(xs, 99):>10.2f}{max(xs):>10.2f}")
    out.append(f"frames {s.frames}, with the pad {s.detections}; (detector) = one frame alone, full search, "
               "not a latency; (det. CPU) = its CPU time, independent of other load")
    if live:
        try:
            load = os.getloadavg()[0]
            out.append(f"load average {load:.2f} on {os.cpu_count()} cores (other processes inflate the tails)")
        except OSError:
            pass
    if cpu_pct is not None:
        out.append(f"CPU {cpu_pct:.1f} % of one core")
    period_ms = 1e3 / control_hz
    # setpoint includes the wait for the next control tick (up to one period): its p99 cannot be below it
    out.append(f"goal: capture -> deliver p99 <= 10 ms; capture -> setpoint p99 <= 10 ms + one control period "
               f"({10 + period_ms:.0f} ms at {control_hz:g} Hz) (thesis: 50-120 ms); CPU <= 30 % of one core at 30 Hz")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="scripts/bench_latency.py", description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__.split("\n\n", 1)[1])
    ap.add_argument("--mode", choices=("pipeline", "demo", "record"), default="pipeline")
    ap.add_argument("--scenario", default="bench_ueye752",
                    help="sitl scenario (demo mode; default bench_ueye752: 752x480 at 30 Hz, no simulated delay)")
    ap.add_argument("--companion-config", default="bench-px4-ueye752.yaml",
                    help="config/ file the companion runs with in demo mode (its camera calibration must match)")
    ap.add_argument("--timeout", type=float, default=180.0, help="seconds to wait for touchdown (demo mode)")
    ap.add_argument("--workdir", help="keep the demo's logs and records here (default: a temp dir)")
    ap.add_argument("--duration", type=float, default=10.0, help="seconds measured (pipeline; /proc sampling)")
    ap.add_argument("--camera-hz", type=float, default=30.0)
    ap.add_argument("--control-hz", type=float, default=50.0)
    ap.add_argument("--height", type=float, default=4.0, help="camera height above the pad (pipeline), m")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--frames", type=int, default=45, help="distinct frames rendered and cycled (pipeline)")
    ap.add_argument("--record", help="flight record directory (record mode)")
    ap.add_argument("--pid", type=int, help="daemon pid to sample CPU from (record mode)")
    ap.add_argument("--json", action="store_true", help="end with one JSON line")
    args = ap.parse_args(argv)

    info: dict[str, Any] = {"mode": args.mode}
    cpu_pct: float | None
    if args.mode == "pipeline":
        _raise_priority()
        info["nice"] = os.nice(0)
        s, cpu_pct, more = run_pipeline(args.duration, args.camera_hz, args.control_hz, args.height, args.seed,
                                        n_frames=max(1, args.frames))
        info.update(more)
        info.update({"resolution": "752x480", "camera_hz": args.camera_hz, "control_hz": args.control_hz,
                     "duration_s": args.duration})
    elif args.mode == "demo":
        import tempfile

        wd = Path(args.workdir or tempfile.mkdtemp(prefix="bench-latency-"))
        wd.mkdir(parents=True, exist_ok=True)
        try:
            s, cpu_pct, more = run_demo(args.scenario, args.seed, args.timeout, wd, args.companion_config)
        except RuntimeError as err:
            print(f"bench_latency: {err}", file=sys.stderr)
            return 1
        info.update(more)
        info.update({"workdir": str(wd), "companion_config": args.companion_config, "nice": NICE})
    else:
        if not args.record:
            print("bench_latency: --mode record needs --record DIR", file=sys.stderr)
            return 2
        s = from_record(args.record)
        cpu_pct = sample_pid_cpu(args.pid, args.duration) if args.pid else None
        info["record"] = args.record
    print(table(s, cpu_pct, control_hz=args.control_hz, live=args.mode != "record"))
    if args.json:
        res = {
            "latency_p50_ms": percentile(s.setpoint_ms, 50),
            "latency_p99_ms": percentile(s.setpoint_ms, 99),
            "cpu_pct_one_core": cpu_pct,
            "detect_p50_ms": percentile(s.detect_ms, 50),
            "detect_p99_ms": percentile(s.detect_ms, 99),
            "deliver_p50_ms": percentile(s.deliver_ms, 50),
            "deliver_p99_ms": percentile(s.deliver_ms, 99),
            "detector_alone_p50_ms": percentile(s.isolated_ms, 50),
            "detector_cpu_p50_ms": percentile(s.isolated_cpu_ms, 50),
            "detector_cpu_p99_ms": percentile(s.isolated_cpu_ms, 99),
            "load_avg_1min": os.getloadavg()[0],
            "frames": s.frames,
            "detections": s.detections,
            **info,
        }
        print(json.dumps({k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in res.items()}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
