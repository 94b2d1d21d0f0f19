"""End to end: ``python -m sitl`` streams rendered frames to a vision client in another process."""

import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

from vision.sources import SitlSocketSource

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.e2e
def test_sitl_process_streams_frames_to_vision_source():
    cmd = [sys.executable, "-m", "sitl", "--scenario", "hover", "--camera-port", "0", "--duration", "20",
           "--no-console", "--quiet", "--api-local-port", "0", "--gcs-local-port", "0",
           "--api-port", "9", "--gcs-port", "9"]  # discard port: nobody listens, nothing to answer
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONUNBUFFERED": "1"})
    src = None
    try:
        port = None
        t0 = time.monotonic()
        while port is None and time.monotonic() - t0 < 30:
            line = proc.stderr.readline()
            if not line:
                if proc.poll() is not None:
                    break
                continue
            m = re.search(r"streaming on tcp://127\.0\.0\.1:(\d+)", line)
            if m:
                port = int(m.group(1))
        assert port, f"no camera port announced (rc={proc.poll()})"
        # capture times are autopilot boot time; a real companion maps them with TIMESYNC
        from sitl.camera import load_camera_config
        from sitl.scenario import load_scenario

        cam = load_camera_config(load_scenario("hover").camera)
        size = (cam.width_px, cam.height_px)
        src = SitlSocketSource("127.0.0.1", port, lambda us: us * 1e-6, clock=lambda: 1e9, expected_size=size)
        frames = []
        t0 = time.monotonic()
        while len(frames) < 5 and time.monotonic() - t0 < 20:
            f = src.read(1.0)
            if f is not None:
                frames.append(f)
        assert len(frames) == 5, src.stats
        assert [f.frame_id for f in frames] == sorted(f.frame_id for f in frames)
        assert all(b.t_capture_s > a.t_capture_s for a, b in zip(frames, frames[1:]))
        assert frames[0].image.shape == (size[1], size[0]) and src.stats.protocol_errors == 0
    finally:
        if src is not None:
            src.close()
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=5)
