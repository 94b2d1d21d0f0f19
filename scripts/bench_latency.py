#!/usr/bin/env python3
"""Latency from frame capture to the setpoint that used it, and the companion's CPU use.

One command (the default, ``--mode bench``)::

    python scripts/bench_latency.py --baseline f1b5f2e --json     # f1b5f2e: the tree before issue 13

runs, each in a fresh process, ``--rounds`` interleaved rounds of: the ``pipeline`` measurement
on a quiet machine, then the same with a CPU hog on every core (``CpuHog``: one busy process per
core at nice 0, SCHED_OTHER, each ending by itself and killed at the end of its block), for this
tree and, with ``--baseline REF``, for REF checked out in a temporary ``git worktree`` (removed
afterwards; the same measurement code runs on REF's sources, with REF's own control schedule);
then a whole real-time landing (``demo``) under the hog; with ``--priority-compare`` also the loaded
pipeline at each priority (``--priority``: none = nice 0, nice = -5, fifo = SCHED_FIFO 10 as the
systemd unit runs the daemon; default fifo).  One table, and with ``--json`` one JSON line:
``latency_p50_ms``, ``latency_p99_ms``, ``cpu_pct_one_core`` (quiet, this tree),
``latency_p99_ms_loaded``, ``landed_loaded`` (the landing under the hog: on the pad, final ACK
ACCEPTED, no stale-input abort), ``stages_ms`` (p50, p99 per stage), ``baseline`` {the same keys}.

The single measurements (``--mode``):

``pipeline``
    The daemon's own camera path in one process, in real time: the
    companion's ``CameraWorker`` thread (AprilTag detection + pose off the
    loop) hands each result to an asyncio loop with ``call_soon_threadsafe``,
    where a real ``guidance.lander.Lander`` (tracking the pad) is stepped on
    the tree's own control schedule (``companion.control_clock.ControlLoop``:
    at once when a frame's measurement arrives, else at the control rate; a
    tree without it: the fixed 50 Hz tick the daemon ran before), with the
    telemetry fed at the daemon's stream rates, and each setpoint encoded as
    SET_ATTITUDE_TARGET (MAVLink 2) and sent as a UDP datagram.
    Frames are 752x480 (config/cameras/ueye752), rendered beforehand by the
    sitl camera (rendering is the simulator's cost, not the companion's) and
    released at the camera rate (30 Hz default); a frame's capture instant
    is the moment the source releases it.  CPU is this process's
    ``os.times()`` (user + system) over the measuring window, as % of one
    core: the camera + detection + core, without the MAVLink traffic.
    ``--detector-threads N`` runs the tracker's libapriltag with N worker
    threads instead of the daemon's 1 (to measure the pool on a quiet
    machine; the detections then differ slightly: docs/latency.md).

``offline``
    The pipeline's work without real time, for CPU figures a loaded machine cannot blur: the
    same core, tracker and encoder fed the same streams (attitude 100 Hz, IMU 50 Hz with noise,
    nav + target GPS 10 Hz, frames at the camera rate, steps on the daemon's
    ``StepClock``) on a simulated clock with jittered stamps (real-time dts never repeat, so the
    per-dt caches must not hit more than in flight).  Each call's CPU (``time.thread_time``) is
    booked to the daemon thread that runs it: loop (core intake + steps, encode) and camera
    (core lookups, detector); % of one core per simulated second.  Open loop, so two trees given
    the same seed see the same inputs and ``setpoint_sha256`` (every setpoint and prediction)
    must match when their cores compute the same bits.  ``--lander NAME`` measures a config/
    lander (the daemon's presets fly lander_tuned; default ``Lander()``, as ``pipeline``).
    Compare trees with ``--tree DIR``, e.g. ``--tree /work/main``.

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

``setpoint`` ends when the setpoint's datagram has been sent.  Stages of it (pipeline mode, per
frame): read (capture -> the worker has the frame), detect (tracker: attitude lookup, detection,
pose), handover (worker -> the loop's callback), to_step (feeding the core, waiting for the step);
per step: step (core.step), encode (SET_ATTITUDE_TARGET + MAVLink framing), send (sendto).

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

def _tree_from_argv(argv: list[str]) -> Path:
    """The source tree measured: ``--tree DIR`` (a checkout of another commit, see ``--baseline``), else this one."""
    for i, a in enumerate(argv):
        if a == "--tree" and i + 1 < len(argv):
            return Path(argv[i + 1]).resolve()
        if a.startswith("--tree="):
            return Path(a.split("=", 1)[1]).resolve()
    return Path(__file__).resolve().parents[1]


TREE = _tree_from_argv(sys.argv)
sys.path.insert(0, str(TREE))

import numpy as np  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402


# ------------------------------------------------------------------ statistics
STAGES = ("read", "detect", "handover", "to_step", "step", "encode", "send")

def percentile(xs: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(xs, dtype=float), q)) if xs else float("nan")


@dataclass
class Samples:
    detect_ms: list[float] = field(default_factory=list)
    deliver_ms: list[float] = field(default_factory=list)
    setpoint_ms: list[float] = field(default_factory=list)
    isolated_ms: list[float] = field(default_factory=list)  # detector alone, sequential, no real-time load
    isolated_cpu_ms: list[float] = field(default_factory=list)  # ... its CPU time (thread_time)
    # per-stage breakdown (pipeline mode): read, detect, handover, to_step (per frame used by a step),
    # step, encode, send (per step)
    stage_ms: dict[str, list[float]] = field(default_factory=lambda: {k: [] for k in STAGES})
    frames: int = 0
    detections: int = 0


def cpu_seconds_self() -> float:
    t = os.times()
    return t.user + t.system


def cpu_seconds_threads() -> dict[str, float]:
    """utime + stime per thread of this process (name -> seconds, summed over same-named threads)."""
    out: dict[str, float] = {}
    names = {th.native_id: th.name for th in threading.enumerate()}
    for task in Path("/proc/self/task").iterdir():
        try:
            name = names.get(int(task.name), "other")
            data = (task / "stat").read_text()
        except OSError:
            continue
        rest = data[data.rindex(")") + 2 :].split()
        out[name] = out.get(name, 0.0) + (int(rest[11]) + int(rest[12])) / os.sysconf("SC_CLK_TCK")
    return out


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


def _scheduler(clock, control_hz: float, step) -> tuple[Any, str]:
    """The tree's own control schedule: ``companion.control_clock.ControlLoop`` where it exists
    (a measurement kicks a step), else the fixed tick on absolute deadlines the daemon ran before."""
    period = 1.0 / control_hz
    try:
        from companion.control_clock import ControlLoop
        from companion.daemon import MIN_STEP_GAP_FRACTION
    except ImportError:
        ControlLoop = None  # noqa: N806 - the baseline tree
    if ControlLoop is not None:
        return ControlLoop(clock, period, MIN_STEP_GAP_FRACTION * period, step), "kick"

    class _FixedTick:  # companion.daemon._every(1 / control_hz, control_tick) before issue 13
        steps = measured_steps = 0

        def kick(self) -> None:
            pass

        async def run(self) -> None:
            next_t = clock()
            while True:
                now = clock()
                step(now, now - next_t, False)
                self.steps += 1
                next_t += period
                now = clock()
                if next_t < now - period:
                    next_t = now
                await asyncio.sleep(max(0.0, next_t - now))

    return _FixedTick(), "tick"


def run_pipeline(duration_s: float, camera_hz: float, control_hz: float, height_m: float, seed: int,
                 warmup_s: float = 1.0, n_frames: int = 45, detector_threads: int = 1,
                 lander: str | None = None) -> tuple[Samples, float, dict[str, Any]]:
    import socket

    import vision
    from companion.camera_worker import CameraWorker
    from companion.mavlink_codec import MavCodec
    from companion import telemetry as tm
    from estimation.measurements import (
        AttitudeSample,
        ImuSample,
        PadObservation,
        TargetGpsSample,
        VehicleNavSample,
    )

    images, model, extr = _render_frames(n_frames, height_m, seed)
    layout = vision.load_pad_layout("default")
    # the daemon's tracker has the default config (1 detector thread); --detector-threads N measures
    # libapriltag's worker pool instead (its detections differ slightly with the thread count: docs/latency.md)
    tcfg = None
    if detector_threads != 1:
        tcfg = vision.TrackerConfig(detector=vision.DetectorConfig(threads=detector_threads))
    tracker = vision.PadTracker(model, layout, tcfg, extr.R_q_c, extr.p_q_c_m)
    clock = time.monotonic
    core = _make_lander(lander)
    lock = threading.Lock()
    s = Samples()
    # the detector alone, one frame after another on an idle loop (full-frame search): its intrinsic cost
    R_level = Rotation.from_euler("z", 0.4)
    for k, img in enumerate(images * 2):
        t0, c0 = time.perf_counter(), time.thread_time()
        tracker.process(vision.Frame(k, float(k), img), R_level, None)
        s.isolated_ms.append((time.perf_counter() - t0) * 1e3)
        s.isolated_cpu_ms.append((time.thread_time() - c0) * 1e3)  # CPU only: what load cannot inflate
    tracker = vision.PadTracker(model, layout, tcfg, extr.R_q_c, extr.p_q_c_m)
    # frames fed, not yet used by a step: (t_capture, t_read, t_done, t_on_loop)
    pending: list[tuple[float, float, float, float]] = []
    measuring = [False]
    info: dict[str, Any] = {}
    # the setpoint goes out as the daemon sends it: SET_ATTITUDE_TARGET, MAVLink 2 framing, one UDP datagram
    codec = MavCodec(1, 191)
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    out = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    out.setblocking(False)
    out.connect(sink.getsockname())

    async def main() -> float:
        loop = asyncio.get_running_loop()
        t0 = clock()
        rng = np.random.default_rng(seed)
        started = [False]

        def feed(t: float, imu: bool = True) -> None:
            R = Rotation.from_euler("ZYX", [0.4, rng.normal(0, 0.01), rng.normal(0, 0.01)])
            core.on_attitude(AttitudeSample(t, R, np.zeros(3)))
            if imu:
                core.on_imu(ImuSample(t, np.array([0.0, 0.0, 9.81]), np.zeros(3)))

        async def autopilot() -> None:
            """What the daemon's link side feeds at its default stream rates: attitude 100 Hz, IMU 50 Hz,
            nav + target GPS 10 Hz."""
            k = 0
            t_next = clock()
            while True:
                t = clock()
                with lock:
                    feed(t, imu=k % 2 == 0)
                    if k % 10 == 0:
                        core.on_nav(VehicleNavSample(t, np.array([0.0, 0.0, height_m]), np.zeros(3)))
                        core.on_target_gps(TargetGpsSample(t, np.zeros(3), np.zeros(3)))
                k += 1
                t_next += 0.01
                await asyncio.sleep(max(0.0, t_next - clock()))

        def step(t: float, late_s: float, measured: bool) -> None:
            with lock:
                if not started[0] and t - t0 > 0.3:
                    ok, why = core.start(t)
                    started[0] = True
                    info["start"] = [ok, why]
                ts = time.perf_counter()
                sp = core.step(t)
            te = time.perf_counter()
            msg = tm.set_attitude_target(sp, time_boot_ms=int(t * 1e3), target_system=1, target_component=1,
                                         yaw_enu_rad=0.4)
            data = codec.encode(msg)
            tn = time.perf_counter()
            try:
                out.send(data)
            except BlockingIOError:
                pass
            t_after = clock()
            tx = time.perf_counter()
            if measuring[0]:
                info["steps_measured"] = info.get("steps_measured", 0) + 1
                s.stage_ms["step"].append((te - ts) * 1e3)
                s.stage_ms["encode"].append((tn - te) * 1e3)
                s.stage_ms["send"].append((tx - tn) * 1e3)
                for t_cap, t_read, t_done, t_loop in pending:
                    s.setpoint_ms.append((t_after - t_cap) * 1e3)
                    if math.isfinite(t_read):
                        s.stage_ms["read"].append((t_read - t_cap) * 1e3)
                        s.stage_ms["detect"].append((t_done - t_read) * 1e3)
                    s.stage_ms["handover"].append((t_loop - t_done) * 1e3)
                    s.stage_ms["to_step"].append((t - t_loop) * 1e3)
            pending.clear()

        ctl, kind = _scheduler(clock, control_hz, step)
        info["schedule"] = kind

        def on_detection(result: Any, t_read: float, t_done: float) -> None:
            t = clock()
            with lock:
                core.on_frame_detections(result)
            if isinstance(result, PadObservation):
                if measuring[0]:
                    s.deliver_ms.append((t - result.t_capture_s) * 1e3)
                    pending.append((result.t_capture_s, t_read, t_done, t))
                ctl.kick()
            if measuring[0]:
                s.frames += 1
                s.detections += isinstance(result, PadObservation)

        def deliver(result: Any, frame: Any, t_done: float) -> None:
            if measuring[0] and type(result).__name__ == "PadObservation":
                s.detect_ms.append((t_done - frame.t_capture_s) * 1e3)
            loop.call_soon_threadsafe(on_detection, result, getattr(worker, "last_t_read_s", math.nan), t_done)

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
        tasks = [asyncio.ensure_future(autopilot()), asyncio.ensure_future(ctl.run())]
        try:
            await asyncio.sleep(warmup_s)
            measuring[0] = True
            steps0 = ctl.steps
            cpu0, wall0, th0 = cpu_seconds_self(), clock(), cpu_seconds_threads()
            await asyncio.sleep(duration_s)
            cpu = cpu_seconds_self() - cpu0
            wall = clock() - wall0
            th1 = cpu_seconds_threads()
            info["cpu_pct_threads"] = {k: round(100.0 * (v - th0.get(k, 0.0)) / wall, 1) for k, v in th1.items()
                                       if v - th0.get(k, 0.0) > 0.0}
            measuring[0] = False
        finally:
            for tk in tasks:
                tk.cancel()
            await asyncio.gather(*tasks, return_exceptions=True)
            worker.stop()
        info["phase"] = core.phase.value
        info["steps"] = ctl.steps - steps0
        info["step_rate_hz"] = round((ctl.steps - steps0) / wall, 1)
        info["worker"] = {"frames": worker.stats.frames, "detections": worker.stats.detections,
                          "dropped": worker.stats.dropped, "too_old": worker.stats.too_old}
        info["tracker"] = {"search": tracker.stats.search_frames, "track": tracker.stats.track_frames,
                           "window_fallbacks": tracker.stats.window_fallbacks}
        return 100.0 * cpu / wall

    try:
        cpu_pct = asyncio.run(main())
    finally:
        sink.close()
        out.close()
    return s, cpu_pct, info



def _make_lander(name: str | None) -> Any:
    """The measured core: ``Lander()`` defaults (the pipeline's since issue 13), or a config/ lander
    by name (``--lander``; the daemon's presets fly lander_tuned)."""
    from guidance.lander import Lander

    if not name:
        return Lander(autopilot="px4")
    from guidance.params import load_lander_config

    return Lander(load_lander_config(name), autopilot="px4")


# ------------------------------------------------------------------ offline mode
def run_offline(duration_s: float, camera_hz: float, control_hz: float, height_m: float, seed: int,
                n_frames: int = 45, warmup_s: float = 1.0, lander: str | None = None) -> dict[str, Any]:
    """The pipeline's work without real time: the same core, tracker and inputs on a simulated clock,
    each call's CPU time (``time.thread_time``) booked to the thread that runs it in the daemon.

    Stamps jitter (normal, 0.3 ms) as a real link's do, so the per-dt caches behave as in real time
    (a lockstep dt repeats; a real one never does).  The schedule: attitude 100 Hz, IMU 50 Hz, nav +
    target GPS 10 Hz; a frame every 1 / camera_hz s, looked up (``attitude_at``,
    ``predict_p_rel_q0``) and detected 1 ms after capture, fed to the core 5 ms after it and kicking a
    step; steps on ``companion.control_clock.StepClock`` (the daemon's schedule).  The inputs do not
    depend on the outputs (open loop), so two trees given the same seed see the same inputs: their
    setpoint streams (``setpoint_sha256``) must agree to the bit when the core computes the same.
    ``lander``: a config/ lander name (``--lander``; the daemon's presets fly lander_tuned), else the
    pipeline's ``Lander()`` defaults.
    """
    import hashlib
    import heapq

    import vision
    from companion import telemetry as tm
    from companion.control_clock import StepClock
    from companion.daemon import MIN_STEP_GAP_FRACTION
    from companion.mavlink_codec import MavCodec
    from estimation.measurements import AttitudeSample, ImuSample, PadObservation, TargetGpsSample, VehicleNavSample

    images, model, extr = _render_frames(n_frames, height_m, seed)
    layout = vision.load_pad_layout("default")
    tracker = vision.PadTracker(model, layout, None, extr.R_q_c, extr.p_q_c_m)
    core = _make_lander(lander)
    codec = MavCodec(1, 191)
    rng = np.random.default_rng(seed)
    t0 = 1000.0
    t_end = t0 + warmup_s + duration_s
    jit = 0.0003
    ev: list[tuple[float, int, str, Any]] = []  # (time, tie-break, kind, payload)
    n = 0

    def push(t: float, kind: str, payload: Any = None) -> None:
        nonlocal n
        heapq.heappush(ev, (t, n, kind, payload))
        n += 1

    k = 0
    while t0 + k * 0.01 < t_end + 0.05:
        t = t0 + k * 0.01 + float(rng.normal(0.0, jit))
        push(t, "att", (k, float(rng.normal(0, 0.01)), float(rng.normal(0, 0.01))))
        if k % 2 == 0:  # sensor noise: a real yaw rate turns the state every step (rotate_state_blocks)
            push(t + float(abs(rng.normal(0.0, jit))), "imu",
                 (np.array([0.0, 0.0, 9.81]) + rng.normal(0.0, 0.05, 3), rng.normal(0.0, 0.02, 3)))
        if k % 10 == 0:
            push(t + 0.0005, "nav")
        k += 1
    fr = 0
    while t0 + 0.6 + fr / camera_hz < t_end:
        t_cap = t0 + 0.6 + fr / camera_hz + float(rng.normal(0.0, jit))
        push(t_cap + 0.001, "frame", (fr, t_cap))
        fr += 1
    sched = StepClock(1.0 / control_hz, MIN_STEP_GAP_FRACTION / control_hz)
    cpu = {"core_loop": 0.0, "core_camera": 0.0, "detector": 0.0, "encode": 0.0, "inputs": 0.0}
    digest = hashlib.sha256()
    setpoints: list[list[float]] = []
    started = False
    counts = {"steps": 0, "frames": 0, "detections": 0, "attitude": 0, "imu": 0}
    clock = time.thread_time
    t_meas = t0 + warmup_s

    def book(key: str, c0: float, t: float) -> None:
        if t >= t_meas:
            cpu[key] += clock() - c0

    def do_step(t: float, measured: bool) -> None:
        nonlocal started
        c0 = clock()
        if not started and t - t0 > 0.3:
            core.start(t)
            started = True
        sp = core.step(t)
        book("core_loop", c0, t)
        c0 = clock()
        codec.encode(tm.set_attitude_target(sp, time_boot_ms=int(t * 1e3), target_system=1, target_component=1,
                                            yaw_enu_rad=0.4))
        book("encode", c0, t)
        row = [t, sp.roll_rad, sp.pitch_rad, sp.yaw_rate_radps, sp.thrust_norm, float(measured)]
        digest.update(np.asarray(row, dtype=float).tobytes())
        digest.update(sp.phase.value.encode())
        setpoints.append(row)
        if t >= t_meas:
            counts["steps"] += 1

    first = sched.due(t0)
    do_step(t0, False)
    sched.stepped(first, t0)
    while ev:
        t, _, kind, payload = heapq.heappop(ev)
        if t >= t_end:
            break
        # steps due before this event run first (StepClock: a kick now, else the control period)
        while True:
            due = sched.due(t)
            if due.t_s >= t:
                break
            do_step(due.t_s, due.measured)
            sched.stepped(due, due.t_s)
        if kind == "att":
            kk, roll, pitch = payload
            c0 = clock()
            R = Rotation.from_euler("ZYX", [0.4, pitch, roll])  # the link's work, not the core's
            s = AttitudeSample(t, R, np.zeros(3))
            book("inputs", c0, t)
            c0 = clock()
            core.on_attitude(s)
            book("core_loop", c0, t)
            counts["attitude"] += t >= t_meas
        elif kind == "imu":
            s = ImuSample(t, *payload)
            c0 = clock()
            core.on_imu(s)
            book("core_loop", c0, t)
            counts["imu"] += t >= t_meas
        elif kind == "nav":
            c0 = clock()
            core.on_nav(VehicleNavSample(t, np.array([0.0, 0.0, height_m]), np.zeros(3)))
            core.on_target_gps(TargetGpsSample(t, np.zeros(3), np.zeros(3)))
            book("core_loop", c0, t)
        elif kind == "frame":
            fr_i, t_cap = payload
            c0 = clock()
            R = core.attitude_at(t_cap)
            pred = core.predict_p_rel_q0(t_cap)
            book("core_camera", c0, t)
            if pred is not None:
                digest.update(np.asarray(pred, dtype=float).tobytes())
            c0 = clock()
            result = tracker.process(vision.Frame(fr_i + 1, t_cap, images[fr_i % len(images)]), R, pred)
            book("detector", c0, t)
            push(t_cap + 0.005, "deliver", result)
            counts["frames"] += t >= t_meas
        elif kind == "deliver":
            c0 = clock()
            core.on_frame_detections(payload)
            book("core_loop", c0, t)
            if isinstance(payload, PadObservation):
                sched.kick(t)
                counts["detections"] += t >= t_meas
    pct = {k: round(100.0 * v / duration_s, 2) for k, v in cpu.items()}
    loop_pct = pct["core_loop"] + pct["encode"]
    cam_pct = pct["core_camera"] + pct["detector"]
    return {"cpu_pct": pct, "core_pct_one_core": round(pct["core_loop"] + pct["core_camera"], 2),
            "loop_thread_pct": round(loop_pct, 2), "camera_thread_pct": round(cam_pct, 2),
            "cpu_pct_one_core": round(loop_pct + cam_pct, 2),
            "setpoint_sha256": digest.hexdigest(), "phase": core.phase.value, "counts": counts,
            "setpoints": setpoints}


# ------------------------------------------------------------------ priority
NICE = -5  # scripts/precland.service.in Nice=-5 (before issue 13 the unit's only priority setting)
FIFO_PRIORITY = 10  # SCHED_FIFO priority of the "fifo" setting (the unit's CPUSchedulingPriority)
PRIORITIES = ("none", "nice", "fifo")
_priority = "fifo"


def apply_priority(kind: str, pid: int = 0) -> str:
    """Run ``pid`` (0 = this process) as the unit would: ``none`` = nice 0, SCHED_OTHER;
    ``nice`` = Nice=-5; ``fifo`` = CPUSchedulingPolicy=fifo, CPUSchedulingPriority=10.
    Returns what was applied ("... (not permitted)" when the kernel refused)."""
    try:
        if kind == "fifo":
            os.sched_setscheduler(pid, os.SCHED_FIFO, os.sched_param(FIFO_PRIORITY))
            return f"SCHED_FIFO {FIFO_PRIORITY}"
        os.sched_setscheduler(pid, os.SCHED_OTHER, os.sched_param(0))
        os.setpriority(os.PRIO_PROCESS, pid, NICE if kind == "nice" else 0)
        return f"nice {NICE if kind == 'nice' else 0}"
    except (OSError, AttributeError) as err:
        return f"{kind} (not permitted: {err})"


def _raise_priority() -> None:
    """preexec for the real-time processes of demo mode (``--priority``; ignored where not permitted)."""
    apply_priority(_priority)


def _sitl_priority() -> None:
    """sitl plays the autopilot, which has a processor of its own on a vehicle: never below the
    daemon (SCHED_FIFO with it, else nice -5), so a starved simulator is not measured as the daemon."""
    apply_priority("fifo" if _priority == "fifo" else "nice")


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

    repo = TREE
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
                                stdin=subprocess.DEVNULL, text=True, preexec_fn=_sitl_priority)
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
        t_end = time.monotonic() + 120.0  # TIMESYNC converges slowly on a loaded machine (round trips > 50 ms discarded)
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
        # landed = on the pad, the land command's final ACK ACCEPTED, and no stale-input abort
        err_text = (workdir / "companion.err").read_text(errors="replace")
        info["stale_aborts"] = sum(1 for ln in err_text.splitlines() if "landing ended" in ln and "stale" in ln)
        td = info["touchdown"]
        info["landed"] = bool(td and td.get("on_pad") and "ACCEPTED" in " ".join(info.get("gcs", []))
                              and info["stale_aborts"] == 0)
        ends = [ln.split("landing ended:", 1)[1].strip() for ln in err_text.splitlines() if "landing ended:" in ln]
        info["landing_end"] = ends[-1] if ends else None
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
def table(s: Samples, cpu_pct: float | None, *, live: bool = True) -> str:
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
    if any(s.stage_ms.values()):
        out.append("stages (capture -> setpoint sent, per frame; step / encode / send per control step):")
        for name in STAGES:
            xs = s.stage_ms[name]
            if xs:
                out.append(f"  {name:<10}{len(xs):>6}{percentile(xs, 50):>10.3f}{percentile(xs, 90):>10.3f}"
                           f"{percentile(xs, 99):>10.3f}{max(xs):>10.3f}")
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
    # The core is stepped when a frame's measurement arrives (companion.control_clock), so the
    # setpoint no longer waits for the next control tick: issue 13's goals apply to it directly.
    out.append("goal: capture -> setpoint p99 <= 10 ms, p50 <= 5 ms on a quiet machine, p99 <= 30 ms with a "
               "CPU hog on every core (thesis: 50-120 ms); CPU <= 15 % of one core at 30 Hz")
    return "\n".join(out)


# ------------------------------------------------------------------ bench mode (the one command)
HOG_SRC = """
import os, sys, time
os.setpriority(os.PRIO_PROCESS, 0, 0)  # normal priority whatever the parent runs at
end = time.monotonic() + float(sys.argv[1])
while time.monotonic() < end:
    pass
"""


class CpuHog:
    """One busy process per core at normal priority (nice 0, SCHED_OTHER), each ending by itself after
    ``max_s`` and killed on exit of the ``with`` block, whatever happens inside it."""

    def __init__(self, max_s: float, n: int | None = None) -> None:
        self.max_s = max_s
        self.n = n or os.cpu_count() or 1
        self.procs: list[Any] = []

    def __enter__(self) -> "CpuHog":
        import subprocess

        for _ in range(self.n):
            self.procs.append(subprocess.Popen([sys.executable, "-c", HOG_SRC, str(self.max_s)],
                                               stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                               stderr=subprocess.DEVNULL, start_new_session=True,
                                               preexec_fn=lambda: os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))))
        time.sleep(0.3)
        return self

    def __exit__(self, *exc: object) -> None:
        for p in self.procs:
            if p.poll() is None:
                p.kill()
        for p in self.procs:
            p.wait()
        self.procs.clear()


def _temp_worktree(ref: str) -> tuple[Path, str]:
    """``git worktree add --detach`` of ``ref`` in a temp dir; (path, full commit)."""
    import subprocess
    import tempfile

    here = Path(__file__).resolve().parents[1]
    commit = subprocess.run(["git", "rev-parse", "--verify", f"{ref}^{{commit}}"], cwd=here, capture_output=True,
                            text=True, check=True).stdout.strip()
    path = Path(tempfile.mkdtemp(prefix="bench-baseline-")) / "tree"
    subprocess.run(["git", "worktree", "add", "--detach", str(path), commit], cwd=here, capture_output=True,
                   text=True, check=True)
    return path, commit


def _remove_worktree(path: Path) -> None:
    import shutil
    import subprocess

    here = Path(__file__).resolve().parents[1]
    subprocess.run(["git", "worktree", "remove", "--force", str(path)], cwd=here, capture_output=True, text=True)
    shutil.rmtree(path.parent, ignore_errors=True)


def run_child(tree: Path, mode: str, args: argparse.Namespace, *, priority: str, timeout_s: float,
              extra: list[str] | None = None) -> dict[str, Any]:
    """This script in ``--mode mode`` on ``tree`` in a fresh process; its JSON line, with the raw
    samples (``samples``) for pooling."""
    import subprocess
    import tempfile

    with tempfile.NamedTemporaryFile(suffix=".json", delete=False) as f:
        raw = Path(f.name)
    argv = [sys.executable, str(Path(__file__).resolve()), "--tree", str(tree), "--mode", mode, "--json",
            "--priority", priority, "--samples-out", str(raw), "--duration", str(args.duration),
            "--camera-hz", str(args.camera_hz), "--control-hz", str(args.control_hz), "--seed", str(args.seed),
            "--frames", str(args.frames), "--detector-threads", str(args.detector_threads),
            *(["--lander", args.lander] if args.lander else []), *(extra or [])]
    try:
        r = subprocess.run(argv, cwd=tree, capture_output=True, text=True, timeout=timeout_s)
        lines = [ln for ln in r.stdout.splitlines() if ln.startswith("{")]
        if r.returncode != 0 or not lines:
            return {"error": (r.stderr.strip().splitlines() or ["no output"])[-1], "samples": {}}
        res = json.loads(lines[-1])
        res["samples"] = json.loads(raw.read_text()) if raw.stat().st_size else {}
        return res
    except subprocess.TimeoutExpired:
        return {"error": f"timed out after {timeout_s:.0f} s", "samples": {}}
    finally:
        raw.unlink(missing_ok=True)


def _pool(runs: list[dict[str, Any]], key: str) -> list[float]:
    return [x for r in runs for x in r.get("samples", {}).get(key, [])]


def _summary(runs: list[dict[str, Any]]) -> dict[str, Any]:
    sp = _pool(runs, "setpoint_ms")
    cpus = [r["cpu_pct_one_core"] for r in runs if r.get("cpu_pct_one_core") is not None]
    out: dict[str, Any] = {"n": len(sp), "p50": percentile(sp, 50), "p90": percentile(sp, 90),
                           "p99": percentile(sp, 99), "max": max(sp) if sp else float("nan"),
                           "cpu": float(np.median(cpus)) if cpus else float("nan"),
                           "detect_p50": percentile(_pool(runs, "detect_ms"), 50),
                           "detect_p99": percentile(_pool(runs, "detect_ms"), 99),
                           "schedule": next((r.get("schedule") for r in runs if r.get("schedule")), "tick"),
                           "errors": [r["error"] for r in runs if "error" in r]}
    for k in STAGES:
        xs = _pool(runs, f"stage_{k}_ms")
        if xs:
            out[f"stage_{k}_p50"], out[f"stage_{k}_p99"] = percentile(xs, 50), percentile(xs, 99)
    return out


def run_bench(args: argparse.Namespace) -> int:
    """Quiet and loaded pipeline runs of this tree (and ``--baseline``'s, interleaved), a real-time
    landing under the hog, optionally the priority settings under the hog; one table, one JSON line."""
    trees: list[tuple[str, Path]] = [("current", Path(__file__).resolve().parents[1])]
    base_path: Path | None = None
    info: dict[str, Any] = {"load_avg_1min_start": os.getloadavg()[0], "cores": os.cpu_count(),
                            "priority": args.priority}
    if args.baseline:
        base_path, commit = _temp_worktree(args.baseline)
        trees.append(("baseline", base_path))
        info["baseline"] = {"ref": args.baseline, "commit": commit}
    # child time limit: rendering + detector warm-up + the measurement; generous, as a child at
    # normal priority under the hog on a loaded machine renders and warms up several times slower
    one = args.duration + 150.0
    res: dict[tuple[str, str], list[dict[str, Any]]] = {}
    landings: dict[str, dict[str, Any]] = {}
    prio: dict[str, list[dict[str, Any]]] = {}
    try:
        for rnd in range(args.rounds):
            order = trees if rnd % 2 == 0 else trees[::-1]  # interleaved, alternating who goes first
            for name, tree in order:
                print(f"# round {rnd + 1}: {name} quiet", file=sys.stderr, flush=True)
                res.setdefault((name, "quiet"), []).append(run_child(tree, "pipeline", args, priority=args.priority,
                                                                     timeout_s=one))
            with CpuHog(max_s=len(order) * one + 10.0):
                for name, tree in order:
                    print(f"# round {rnd + 1}: {name} loaded", file=sys.stderr, flush=True)
                    res.setdefault((name, "loaded"), []).append(run_child(tree, "pipeline", args, priority=args.priority,
                                                                          timeout_s=one))
        if args.priority_compare:
            with CpuHog(max_s=len(PRIORITIES) * args.rounds * one + 10.0):
                for rnd in range(args.rounds):
                    for kind in PRIORITIES:
                        print(f"# priority {kind} loaded", file=sys.stderr, flush=True)
                        prio.setdefault(kind, []).append(run_child(trees[0][1], "pipeline", args, priority=kind,
                                                                   timeout_s=one))
        if args.landing != "none":
            for name, tree in (trees if args.landing == "both" else trees[:1]):
                print(f"# {name}: real-time landing under the hog", file=sys.stderr, flush=True)
                with CpuHog(max_s=args.timeout + 90.0):
                    landings[name] = run_child(tree, "demo", args, priority=args.priority, timeout_s=args.timeout + 90.0,
                                               extra=["--timeout", str(args.timeout), "--scenario", args.scenario])
    finally:
        if base_path is not None:
            _remove_worktree(base_path)
    summ = {k: _summary(v) for k, v in res.items()}
    print(bench_table(summ, landings, {k: _summary(v) for k, v in prio.items()}, info))
    cur_q, cur_l = summ[("current", "quiet")], summ[("current", "loaded")]
    land = landings.get("current", {})
    out: dict[str, Any] = {
        "latency_p50_ms": cur_q["p50"], "latency_p99_ms": cur_q["p99"], "cpu_pct_one_core": cur_q["cpu"],
        "latency_p99_ms_loaded": cur_l["p99"], "latency_p50_ms_loaded": cur_l["p50"],
        "landed_loaded": land.get("landed") if land else None,
        "landing_loaded": {k: land.get(k) for k in ("touchdown", "landing_end", "stale_aborts", "cpu_pct_one_core",
                                                     "latency_p50_ms", "latency_p99_ms", "error") if k in land},
        "stages_ms": {k: [cur_q.get(f"stage_{k}_p50"), cur_q.get(f"stage_{k}_p99")] for k in STAGES},
        "detect_p50_ms": cur_q["detect_p50"], "detect_p99_ms": cur_q["detect_p99"],
        "rounds": args.rounds, "duration_s": args.duration, "camera_hz": args.camera_hz, "control_hz": args.control_hz,
        "load_avg_1min_end": os.getloadavg()[0], **info,
    }
    if ("baseline", "quiet") in summ:
        bq, bl = summ[("baseline", "quiet")], summ[("baseline", "loaded")]
        bland = landings.get("baseline", {})
        out["baseline"].update({"latency_p50_ms": bq["p50"], "latency_p99_ms": bq["p99"], "cpu_pct_one_core": bq["cpu"],
                                "latency_p99_ms_loaded": bl["p99"],
                                "landed_loaded": bland.get("landed") if bland else None})
    if prio:
        out["priority_loaded"] = {k: {"p50": v["p50"], "p99": v["p99"], "cpu": v["cpu"]}
                                  for k, v in ((k, _summary(x)) for k, x in prio.items())}
    errors = ([e for v in summ.values() for e in v["errors"]] + [v["error"] for v in landings.values() if "error" in v]
              + [f"priority {k}: {r['error']}" for k, rs in prio.items() for r in rs if "error" in r])
    if errors:
        out["errors"] = errors
    if args.json:
        print(json.dumps(_finite(out)))
    return 0 if not errors else 1


def _finite(v: Any) -> Any:
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, dict):
        return {k: _finite(x) for k, x in v.items()}
    if isinstance(v, list):
        return [_finite(x) for x in v]
    return v


def bench_table(summ: dict[tuple[str, str], dict[str, Any]], landings: dict[str, dict[str, Any]],
                prio: dict[str, dict[str, Any]], info: dict[str, Any]) -> str:
    def f(x: Any, w: int = 8, d: int = 2) -> str:
        return f"{x:>{w}.{d}f}" if isinstance(x, float) and math.isfinite(x) else f"{'-':>{w}}"

    out = [f"capture -> setpoint sent, 752x480 camera frames at 30 Hz, {info['cores']} cores, "
           f"priority {info['priority']}",
           f"{'tree':<10}{'run':<8}{'step on':<9}{'n':>6}{'p50 ms':>8}{'p90 ms':>8}{'p99 ms':>8}{'max ms':>8}"
           f"{'CPU %':>8}{'det p50':>8}{'det p99':>8}"]
    for (name, run), v in sorted(summ.items(), key=lambda kv: (kv[0][1] != "quiet", kv[0][0] != "current")):
        out.append(f"{name:<10}{run:<8}{v['schedule']:<9}{v['n']:>6}{f(v['p50'])}{f(v['p90'])}{f(v['p99'])}"
                   f"{f(v['max'])}{f(v['cpu'], 8, 1)}{f(v['detect_p50'])}{f(v['detect_p99'])}")
    cur = summ.get(("current", "quiet"), {})
    if any(f"stage_{k}_p50" in cur for k in STAGES):
        out.append("where it goes (current, quiet): " + ", ".join(
            f"{k} {cur.get(f'stage_{k}_p50', float('nan')):.2f}/{cur.get(f'stage_{k}_p99', float('nan')):.2f}"
            for k in STAGES) + " ms (p50/p99)")
    for kind, v in prio.items():
        out.append(f"priority {kind:<5} under the hog: p50 {f(v['p50'], 0)} ms, p99 {f(v['p99'], 0)} ms, "
                   f"CPU {f(v['cpu'], 0, 1)} %")
    for name, land in landings.items():
        if "error" in land:
            out.append(f"landing under the hog ({name}): error: {land['error']}")
            continue
        td = land.get("touchdown") or {}
        out.append(f"landing under the hog ({name}): landed {land.get('landed')}, "
                   f"error {td.get('error_m', float('nan')):.2f} m, end '{land.get('landing_end')}', "
                   f"stale aborts {land.get('stale_aborts')}, companion CPU {f(land.get('cpu_pct_one_core'), 0, 1)} %, "
                   f"record latency p50/p99 {f(land.get('latency_p50_ms'), 0)}/{f(land.get('latency_p99_ms'), 0)} ms")
    out.append(f"load average {info['load_avg_1min_start']:.2f} at the start (other processes inflate the tails); "
               "goals: quiet p50 <= 5 ms, p99 <= 10 ms, CPU <= 15 %; loaded p99 <= 30 ms and a landing")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="scripts/bench_latency.py", description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__.split("\n\n", 1)[1])
    ap.add_argument("--mode", choices=("bench", "pipeline", "offline", "demo", "record"), default="bench")
    ap.add_argument("--baseline", metavar="REF",
                    help="bench mode: also measure this commit (checked out in a temp git worktree), interleaved")
    ap.add_argument("--rounds", type=int, default=2, help="bench mode: interleaved rounds of quiet + loaded runs")
    ap.add_argument("--landing", choices=("current", "both", "none"), default="current",
                    help="bench mode: the real-time landing under the hog for this tree, both trees, or none")
    ap.add_argument("--priority-compare", action="store_true",
                    help="bench mode: also pipeline runs under the hog at each priority (none, nice, fifo)")
    ap.add_argument("--priority", choices=PRIORITIES, default="fifo",
                    help="how the measured process runs: nice 0, nice -5, or SCHED_FIFO 10 as the systemd "
                         "unit runs the daemon (default)")
    ap.add_argument("--tree", help="measure the sources in this directory (set by --baseline)")
    ap.add_argument("--samples-out", help="write the raw samples here as JSON (bench mode pools them)")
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
    ap.add_argument("--detector-threads", type=int, default=1,
                    help="libapriltag worker threads in the pipeline's tracker (the daemon runs 1; results differ "
                         "slightly with the count, see docs/latency.md)")
    ap.add_argument("--record", help="flight record directory (record mode)")
    ap.add_argument("--pid", type=int, help="daemon pid to sample CPU from (record mode)")
    ap.add_argument("--lander", help="pipeline / offline (and bench, passed on): lander config (config/NAME.yaml; "
                                     "the daemon's presets fly lander_tuned); default Lander() defaults")
    ap.add_argument("--json", action="store_true", help="end with one JSON line")
    args = ap.parse_args(argv)

    global _priority
    _priority = args.priority
    if args.mode == "bench":
        return run_bench(args)
    info: dict[str, Any] = {"mode": args.mode, "tree": str(TREE)}
    cpu_pct: float | None
    if args.mode == "offline":
        off = run_offline(args.duration, args.camera_hz, args.control_hz, args.height, args.seed,
                          n_frames=max(1, args.frames), lander=args.lander)
        info["lander"] = args.lander or "Lander() defaults"
        sps = off.pop("setpoints")
        if args.samples_out:
            Path(args.samples_out).write_text(json.dumps({"setpoints": sps}))
        pc = off["cpu_pct"]
        print(f"offline ({args.duration:g} s simulated, thread CPU time, % of one core): "
              f"loop thread {off['loop_thread_pct']:.2f} (core {pc['core_loop']:.2f}, encode {pc['encode']:.2f}), "
              f"camera thread {off['camera_thread_pct']:.2f} (core {pc['core_camera']:.2f}, "
              f"detector {pc['detector']:.2f}); core total {off['core_pct_one_core']:.2f}; "
              f"total {off['cpu_pct_one_core']:.2f}  [inputs built by the bench {pc['inputs']:.2f}, not counted]")
        print(f"counts {off['counts']}, phase {off['phase']}, setpoints sha256 {off['setpoint_sha256'][:16]}")
        if args.json:
            print(json.dumps({**off, **info, "duration_s": args.duration, "camera_hz": args.camera_hz,
                              "control_hz": args.control_hz, "load_avg_1min": os.getloadavg()[0]}))
        return 0
    if args.mode == "pipeline":
        info["priority"] = apply_priority(args.priority)
        sys.setswitchinterval(0.001)  # as companion.daemon.Daemon.run does (the camera thread vs the loop)
        s, cpu_pct, more = run_pipeline(args.duration, args.camera_hz, args.control_hz, args.height, args.seed,
                                        n_frames=max(1, args.frames), detector_threads=max(1, args.detector_threads),
                                        lander=args.lander)
        info.update(more)
        if args.lander:
            info["lander"] = args.lander
        info.update({"resolution": "752x480", "camera_hz": args.camera_hz, "control_hz": args.control_hz,
                     "duration_s": args.duration, "detector_threads": max(1, args.detector_threads)})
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
        info.update({"workdir": str(wd), "companion_config": args.companion_config, "priority": args.priority})
    else:
        if not args.record:
            print("bench_latency: --mode record needs --record DIR", file=sys.stderr)
            return 2
        s = from_record(args.record)
        cpu_pct = sample_pid_cpu(args.pid, args.duration) if args.pid else None
        info["record"] = args.record
    print(table(s, cpu_pct, live=args.mode != "record"))
    if args.samples_out:
        raw = {"setpoint_ms": s.setpoint_ms, "detect_ms": s.detect_ms, "deliver_ms": s.deliver_ms,
               **{f"stage_{k}_ms": v for k, v in s.stage_ms.items()}}
        Path(args.samples_out).write_text(json.dumps(raw))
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
