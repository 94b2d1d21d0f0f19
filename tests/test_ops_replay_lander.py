"""The real landing core, recorded through RecordingLander, is reproduced by replay (and by scripts/replay)."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from companion.flight_record import FlightRecorder, RecordingLander
from companion.replay import replay
from estimation.measurements import (
    AttitudeSample,
    BaroSample,
    FrameMiss,
    ImuSample,
    PadObservation,
    RangeSample,
    TargetGpsSample,
    VehicleNavSample,
)
from guidance.lander import Lander
from guidance.params import LanderConfig

REPO = Path(__file__).resolve().parents[1]


def _record_open_loop_hover(directory, seed=7, duration_s=4.0):
    """Noisy inputs of a vehicle ~4 m above a slowly moving pad; the core runs as in the daemon."""
    rng = np.random.default_rng(seed)
    cfg = LanderConfig()
    rec = FlightRecorder(directory, t_s=0.0, autopilot="px4", lander_config=cfg, auto_flush=False)
    now = [0.0]
    lander = RecordingLander(Lander(cfg, autopilot="px4"), rec, clock=lambda: now[0])
    n = int(duration_s * 100)
    started = None
    for i in range(n):
        t = i * 0.01
        now[0] = t
        R = Rotation.from_euler("ZYX", [0.4, rng.normal(0, 0.02), rng.normal(0, 0.02)])
        lander.on_attitude(AttitudeSample(t, R, rng.normal(0, 0.01, 3)))
        lander.on_imu(ImuSample(t, np.array([0, 0, 9.81]) + rng.normal(0, 0.05, 3), rng.normal(0, 0.01, 3)))
        p_t = np.array([0.3 * t, 0.0, 0.0])
        p_v = p_t + np.array([0.5, -0.3, 4.0]) + rng.normal(0, 0.05, 3)
        if i % 10 == 0:
            lander.on_nav(VehicleNavSample(t, p_v, np.array([0.3, 0, 0]) + rng.normal(0, 0.05, 3)))
            lander.on_baro(BaroSample(t, float(p_v[2] + rng.normal(0, 0.1))))
            lander.on_range(RangeSample(t, float(p_v[2] + rng.normal(0, 0.02))))
        if i % 20 == 0:
            lander.on_target_gps(TargetGpsSample(t, p_t + rng.normal(0, 0.3, 3), np.array([0.3, 0, 0])))
        if i % 3 == 0 and i > 0:
            t_cap = t - 0.04
            if rng.random() < 0.85:
                Rq0 = Rotation.from_euler("z", 0.4).inv()
                p_rel = Rq0.apply(p_t - p_v) + rng.normal(0, 0.03, 3)
                lander.on_frame_detections(PadObservation(t_cap, p_rel, np.eye(3) * 9e-4, Rotation.identity(), frame_id=i))
            else:
                lander.on_frame_detections(FrameMiss(t_cap, frame_id=i))
        if i == 100:
            started = lander.start(t)
        if i % 2 == 0:
            lander.step(t)
    rec.close()
    return started


def test_real_lander_replay_is_exact(tmp_path):
    started = _record_open_loop_hover(tmp_path / "rec")
    assert started[0], started  # the core accepted the start: the replay exercises a landing, not IDLE
    rep = replay(tmp_path / "rec")  # default factory: a fresh guidance.lander.Lander from the header config
    assert rep.steps == 200
    assert rep.reproduced(tol=1e-9), rep
    r = subprocess.run([sys.executable, str(REPO / "scripts" / "replay"), str(tmp_path / "rec"), "--json"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    summary = json.loads(r.stdout.strip().splitlines()[-1])
    assert summary["reproduced"] is True and summary["steps"] == 200
