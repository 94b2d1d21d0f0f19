"""Camera worker: off-loop processing, attitude at capture time, drop / stale / error counting."""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import numpy as np

from companion.camera_worker import CameraWorker
from estimation.measurements import FrameMiss, PadObservation


@dataclass
class F:
    frame_id: int
    t_capture_s: float
    image: object = None


class ListSource:
    def __init__(self, frames) -> None:
        self.frames = list(frames)

    def read(self, timeout_s: float = 0.5):
        if not self.frames:
            time.sleep(0.01)
            return None
        return self.frames.pop(0)

    def close(self) -> None:
        pass


class Core:
    def __init__(self) -> None:
        self.asked: list[float] = []

    def attitude_at(self, t):
        self.asked.append(t)
        return "R" if t >= 1.0 else None

    def predict_p_rel_q0(self, t):
        return np.zeros(3)


class Tracker:
    def __init__(self) -> None:
        self.seen: list[tuple[int, object]] = []

    def process(self, frame, R, pred):
        if frame.frame_id == 6:
            raise RuntimeError("tracker bug")
        self.seen.append((frame.frame_id, R))
        if frame.frame_id % 2:
            return PadObservation(frame.t_capture_s, np.zeros(3), np.eye(3), None)
        return FrameMiss(frame.t_capture_s, frame.frame_id)



def _run_until(worker: CameraWorker, done, timeout_s: float) -> None:
    """Start the worker, wait until ``done()`` or the timeout, stop it (the asserts then say what was missing)."""
    worker.start()
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end and not done():
        time.sleep(0.01)
    worker.stop()

def test_worker_counts_and_delivers_with_capture_time_attitude() -> None:
    frames = [F(1, 0.5), F(2, 1.0), F(3, 1.05), F(3, 1.05), F(7, 1.3), F(6, 1.4), F(8, 1.5)]
    core, tracker = Core(), Tracker()
    delivered: list = []
    w = CameraWorker(lambda: ListSource(frames), tracker, lambda: core, threading.Lock(),
                     lambda res, fr, t: delivered.append(res), clock=lambda: 1.6, max_age_s=10.0)
    _run_until(w, lambda: len(delivered) >= 5, 3.0)
    assert core.asked[:3] == [0.5, 1.0, 1.05]  # the attitude is looked up at each capture instant
    assert [fid for fid, _ in tracker.seen] == [1, 2, 3, 7, 8]
    assert tracker.seen[0][1] is None and tracker.seen[1][1] == "R"
    st = w.stats
    assert st.stale == 1  # the repeated frame 3
    assert st.dropped == 3  # ids 4, 5, 6 missing when 7 came (6 turning up later is not un-dropped)
    assert st.errors == 1  # the tracker's exception was counted, the thread lived on
    assert st.no_attitude == 1
    assert st.detections == 3 and st.misses == 2 and len(delivered) == 5


def test_worker_survives_a_source_that_cannot_open() -> None:
    tries = {"n": 0}

    def open_source():
        tries["n"] += 1
        raise OSError("camera: device /dev/video9 does not exist")

    w = CameraWorker(open_source, Tracker(), lambda: None, threading.Lock(), lambda *a: None, reopen_s=0.05)
    w.start()
    time.sleep(0.3)
    w.stop()
    assert tries["n"] >= 3
    assert "/dev/video9" in w.source_error
    assert not w.frames_recent(time.monotonic(), 1.0)


def test_frames_already_too_old_are_skipped_not_processed() -> None:
    now = time.monotonic()
    frames = [F(1, now - 1.0), F(2, now - 0.9), F(3, now + 0.0)]
    tracker = Tracker()
    w = CameraWorker(lambda: ListSource(frames), tracker, lambda: Core(), threading.Lock(), lambda *a: None, max_age_s=0.25)
    _run_until(w, lambda: w.stats.frames >= 1, 2.0)
    assert [fid for fid, _ in tracker.seen] == [3]
    assert w.stats.too_old == 2


def test_nan_or_future_capture_time_is_dropped_and_does_not_disable_the_stale_check() -> None:
    frames = [F(1, float("nan")), F(2, 99.0), F(3, 1.0), F(4, 1.0), F(5, 1.2)]
    core, tracker = Core(), Tracker()
    delivered: list = []
    w = CameraWorker(lambda: ListSource(frames), tracker, lambda: core, threading.Lock(),
                     lambda res, fr, t: delivered.append(res), clock=lambda: 1.6, max_age_s=10.0)
    _run_until(w, lambda: len(delivered) >= 2, 3.0)
    assert [fid for fid, _ in tracker.seen] == [3, 5]  # NaN, future (t=99 > now 1.6) and repeat dropped
    assert w.stats.stale == 3


def test_a_frozen_driver_re_delivering_one_image_under_fresh_stamps_is_dropped() -> None:
    rng = np.random.default_rng(0)
    a, b = (rng.integers(0, 256, (48, 64), dtype=np.uint8) for _ in range(2))
    b_noisy = b.copy()
    b_noisy[7, 5] ^= 1  # one grey level in one sampled pixel: a new capture, not the same buffer
    frames = [F(1, 1.0, a), F(2, 1.1, a.copy()), F(3, 1.2, a), F(4, 1.3, b), F(5, 1.4, b_noisy)]
    core, tracker = Core(), Tracker()
    delivered: list = []
    w = CameraWorker(lambda: ListSource(frames), tracker, lambda: core, threading.Lock(),
                     lambda res, fr, t: delivered.append(res), clock=lambda: 1.5, max_age_s=10.0)
    _run_until(w, lambda: len(delivered) >= 3, 3.0)
    assert [fid for fid, _ in tracker.seen] == [1, 4, 5]  # 2 and 3: the image of frame 1 again
    assert w.stats.frozen == 2


class DeadServerSource:
    """A camera server that closes every connection at once (the fault matrix's camera_dies_3s):
    each read reconnects, fails and returns None immediately; then the camera comes back."""

    def __init__(self, dead_until: float) -> None:
        self.reads = 0
        self.dead_until = dead_until
        self.i = 0

    def read(self, timeout_s: float = 0.5):
        self.reads += 1
        if time.monotonic() < self.dead_until:
            return None
        time.sleep(0.02)
        self.i += 1
        return F(self.i, time.monotonic() - 0.01)

    def close(self) -> None:
        pass


def test_a_source_failing_at_once_on_every_read_does_not_spin_and_frames_resume() -> None:
    src = DeadServerSource(time.monotonic() + 1.0)
    delivered: list = []
    w = CameraWorker(lambda: src, FrameMissTracker(), lambda: Core(), threading.Lock(),
                     lambda res, fr, t: delivered.append(time.monotonic()), reopen_s=0.2, max_age_s=10.0)
    w.start()
    time.sleep(1.0)
    reads_dead = src.reads
    time.sleep(0.6)
    w.stop()
    assert reads_dead < 60  # was ~3000 reconnects a second before the back-off
    assert w.stats.backoffs > 0
    assert delivered and delivered[0] - (src.dead_until) < 0.35  # back within one back-off step of the camera


class FrameMissTracker:
    def process(self, frame, R, pred):
        return FrameMiss(frame.t_capture_s, frame.frame_id)
