"""``python -m sitl`` extension: render the downward camera and stream it (docs/camera-protocol.md).

``sitl/__main__.py`` calls :func:`add_arguments` and :func:`install`.  Each
camera period a step hook takes the true camera and pad poses at the capture
instant, a worker thread renders the frame (rendering must not stall the
simulation loop), and the frame is published when its delivery time
(capture + fixed delay + jitter, from the scenario) has come in simulated
time.  The header carries the capture time in autopilot boot microseconds
(``World.t_s`` is time since boot), plus the scenario's capture-stamp error
(``camera_stamp_offset_s`` / ``_jitter_s``) when it sets one; no pose.
"""

from __future__ import annotations

import argparse
import heapq
import queue
import sys
import threading
from typing import Any, Callable

import numpy as np
from scipy.spatial.transform import Rotation

from .geometry import mounted_R_q_c
from .render import CameraMotion, CameraSim
from .server import FrameServer


def add_arguments(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("camera (rendered downward camera, streamed over TCP)")
    g.add_argument("--camera-port", type=int, default=5600,
                   help="TCP port of the camera stream, 0 = any free port (default 5600)")
    g.add_argument("--camera-bind", default="127.0.0.1", help="address the camera server binds (default 127.0.0.1)")
    g.add_argument("--no-camera", action="store_true", help="do not render or stream camera frames")


class CameraStreamer:
    """The hook + worker + server triple; usable without ``python -m sitl`` (tests)."""

    def __init__(self, world: Any, host: str = "127.0.0.1", port: int = 0, sim: CameraSim | None = None) -> None:
        self.world = world
        rng = world.rng("camera_render") if hasattr(world, "rng") else np.random.default_rng(0)
        self.cam = sim or CameraSim.from_scenario(world.scenario, rng)
        sc = getattr(world, "scenario", None)
        # the camera as really mounted (scenario camera_mount_error_deg; the companion keeps its config)
        self.R_q_c = mounted_R_q_c(Rotation.from_matrix(self.cam.cam.R_q_c_matrix),
                                   getattr(sc, "camera_mount_error_deg", (0.0, 0.0, 0.0)))
        self.p_q_c_m = np.asarray(self.cam.cam.t_q_c_m, float)
        self.server = FrameServer(host, port)
        self._next_capture = float(world.t_s)
        # Capture-stamp error of the scenario (camera_stamp_offset_s / _jitter_s): the header carries
        # t + offset + jitter * N(0, 1) instead of the exposure instant; own stream, drawn only with jitter.
        self._stamp_offset_s = float(getattr(sc, "camera_stamp_offset_s", 0.0) or 0.0)
        self._stamp_jitter_s = float(getattr(sc, "camera_stamp_jitter_s", 0.0) or 0.0)
        self._stamp_rng = world.rng("camera_stamp") if hasattr(world, "rng") else np.random.default_rng(1)
        self._fid = 0
        self._jobs: queue.Queue = queue.Queue(maxsize=8)
        self._ready: list[tuple[float, int, float, np.ndarray]] = []
        self._lock = threading.Lock()
        self.skipped = 0  # captures dropped because rendering fell behind
        self.render_errors = 0
        self._worker = threading.Thread(target=self._render_loop, name="camera-render", daemon=True)
        self._worker.start()

    @property
    def port(self) -> int:
        return int(self.server.port)

    def hook(self, _sim: Any, _readings: Any) -> None:
        """Step hook: schedule captures, publish frames whose delivery time has come."""
        w = self.world
        t = float(w.t_s)
        if t + 1e-9 >= self._next_capture:
            self._next_capture += self.cam.period_s
            if self._next_capture <= t:  # fell far behind (paused?): resynchronise, no burst
                self._next_capture = t + self.cam.period_s
            self._fid += 1
            R_e_c, p_e_c = w.camera_pose(self.R_q_c, self.p_q_c_m, t)
            R_e_m, p_e_m = w.pad_pose(t)
            tr = w.truth()
            motion = CameraMotion.from_body(tr.R_e_q, tr.omega_q_radps,
                                            tr.v_e_mps, self.R_q_c)
            # autopilot boot time (docs/camera-protocol.md): restarts with a simulated reboot
            t_stamp = t + self._stamp_offset_s - float(getattr(getattr(_sim, "face", None), "boot_offset_s", 0.0))
            if self._stamp_jitter_s > 0.0:
                t_stamp += self._stamp_jitter_s * float(self._stamp_rng.standard_normal())
            job = (t + self.cam.sample_delay_s(), self._fid, t, t_stamp, (R_e_c, p_e_c, R_e_m, p_e_m), motion)
            try:
                self._jobs.put_nowait(job)
            except queue.Full:
                self.skipped += 1
        with self._lock:
            while self._ready and self._ready[0][0] <= t:
                _, fid, t_stamp, img = heapq.heappop(self._ready)
                self.server.publish(fid, int(round(t_stamp * 1e6)), img)

    def _render_loop(self) -> None:
        while True:
            job = self._jobs.get()
            if job is None:
                return
            t_del, fid, t_cap, t_stamp, poses, motion = job
            try:
                img = self.cam.render(*poses, t_s=t_cap, motion=motion)
            except Exception:  # noqa: BLE001 - a bad frame must not kill the simulator; counted
                self.render_errors += 1
                continue
            with self._lock:
                heapq.heappush(self._ready, (t_del, fid, t_stamp, img))

    def close(self) -> None:
        try:
            self._jobs.put(None, timeout=1.0)
        except queue.Full:
            pass
        self._worker.join(timeout=2.0)
        self.server.close()


def install(sim: Any, args: argparse.Namespace) -> Callable[[], None] | None:
    if getattr(args, "no_camera", False):
        return None
    port = int(getattr(args, "camera_port", 5600))
    if not (0 <= port <= 65535):
        print(f"sitl: --camera-port must be 0..65535, got {port}", file=sys.stderr)
        raise SystemExit(2)
    st = CameraStreamer(sim.world, getattr(args, "camera_bind", "127.0.0.1"), port)
    sim.step_hooks.append(st.hook)
    c = st.cam.cam
    print(f"sitl: camera {c.name} {c.width_px}x{c.height_px} @ {st.cam.rate_hz:g} Hz, delay {st.cam.delay_s * 1e3:.0f}"
          f" +- {st.cam.delay_jitter_s * 1e3:.0f} ms, streaming on tcp://{st.server.host}:{st.port}"
          + (f", with decoy pad {sim.world.scenario.decoy_pad} at {list(sim.world.scenario.decoy_offset_m)} m beside pad"
             f" {sim.world.scenario.pad} (drawn: {st.cam.pad.name})" if getattr(sim.world.scenario, "decoy_pad", None) else ""),
          file=sys.stderr)
    return st.close
