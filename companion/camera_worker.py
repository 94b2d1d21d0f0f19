"""Camera capture + pad detection off the event loop.

One thread per camera: it pulls a frame from the source (blocking there is
fine: it is not the loop), asks the landing core for the attitude at the
frame's *capture* instant and the predicted relative position (for the
window), runs the tracker (the AprilTag C library releases the GIL, so the
loop keeps its 50 Hz meanwhile) and hands the result to the loop with
``call_soon_threadsafe``.  The loop side never waits on the camera.

The core is not thread-safe, so the two read-only queries are made under the
``core_lock`` the daemon also holds while it feeds or steps the core; the
lock is held for microseconds, never during detection.

Drops are counted: frame ids that never arrived (the source or transport
dropped them), frames older than the newest already processed, frames already
older than ``max_age_s`` when read (a backlog: skipped so latency stays
bounded), frames the source refused, and *frozen* frames: an image identical to the previous one
(a driver stuck on one buffer re-delivering it under fresh stamps) is dropped, never measured,
because its pad position is from an earlier instant than its stamp says (a silent wrong
measurement).  A real sensor's noise makes two captures never identical; the check is a CRC of a
sparse sample of pixels (~1/35 of them, microseconds).  Nothing raised inside the thread escapes it.
"""

from __future__ import annotations

import logging
import math
import threading
import time
import zlib
from dataclasses import dataclass
from typing import Any, Callable, Protocol

import numpy as np

log = logging.getLogger("precland.camera")

QUICK_NONES_BEFORE_BACKOFF = 5  # empty reads in a row, each back at once, before the worker pauses
QUICK_READ_S = 0.005  # "at once": a read that waited for a frame (33 ms at 30 Hz) and refused it is not spinning


class FrameSource(Protocol):
    """What the worker needs of a camera source (vision's sources satisfy it)."""

    def read(self, timeout_s: float = ...) -> Any: ...  # a vision.Frame or None
    def close(self) -> None: ...


class Tracker(Protocol):
    def process(self, frame: Any, R_e_q_at_capture: Any, predicted_p_rel_q0_m: Any) -> Any: ...


@dataclass
class CameraStats:
    frames: int = 0
    detections: int = 0
    misses: int = 0
    dropped: int = 0  # frame ids skipped by the source / transport
    stale: int = 0  # older than a frame already processed
    no_attitude: int = 0  # no attitude at the capture instant (history gap)
    too_old: int = 0  # older than max_age_s when read: skipped so a backlog cannot grow the latency
    frozen: int = 0  # the same image as the previous frame (a stuck driver): dropped
    errors: int = 0
    # sightings of our tag ids rejected as not the pad (tracker: tilted, ambiguous copies, tags the
    # rest of the layout disagreed with); copied from the tracker's counters after each frame
    rejected_tags: int = 0
    backoffs: int = 0  # pauses after empty reads in a row (a source that fails at once on every read)
    t_last_frame_s: float | None = None  # companion clock, when the last frame was processed
    process_ms_last: float = 0.0


class CameraWorker:
    def __init__(
        self,
        open_source: Callable[[], FrameSource],
        tracker: Tracker | Callable[[], Tracker],
        core: Callable[[], Any],
        core_lock: threading.Lock,
        deliver: Callable[[Any, Any, float], None],
        *,
        clock: Callable[[], float] = time.monotonic,
        read_timeout_s: float = 0.5,
        reopen_s: float = 1.0,
        max_age_s: float = 0.25,
    ) -> None:
        """``open_source()`` opens (and re-opens after a failure) the camera; ``core()``
        returns the current landing core (or None); ``deliver(result, frame, t_done)`` runs
        in the worker thread and must only schedule work onto the loop."""
        self.open_source = open_source
        self._tracker = tracker
        self.core = core
        self.core_lock = core_lock
        self.deliver = deliver
        self.clock = clock
        self.read_timeout_s = read_timeout_s
        self.reopen_s = reopen_s
        self.max_age_s = max_age_s
        self.stats = CameraStats()
        self.source_error = ""
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._last_id: int | None = None
        self._last_t: float | None = None
        self.last_t_read_s = math.nan  # when the frame being delivered was read (latency breakdown)
        self._last_sig: int | None = None
        self._quick_nones = 0  # empty reads in a row that returned at once (see _back_off)

    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, name="camera-worker", daemon=True)
        self._thread.start()

    def stop(self, timeout_s: float = 2.0) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout_s)

    def frames_recent(self, now_s: float, within_s: float) -> bool:
        t = self.stats.t_last_frame_s
        return t is not None and now_s - t <= within_s

    # ------------------------------------------------------------------ thread
    def _tracker_obj(self) -> Tracker:
        if isinstance(self._tracker, type) or not hasattr(self._tracker, "process"):
            self._tracker = self._tracker()  # type: ignore[operator]
        return self._tracker  # type: ignore[return-value]

    def _run(self) -> None:
        source: FrameSource | None = None
        while not self._stop.is_set():
            if source is None:
                try:
                    source = self.open_source()
                    self.source_error = ""
                except Exception as err:  # noqa: BLE001 - a missing camera is a state, not a crash
                    if str(err) != self.source_error:
                        log.warning("camera: %s", err)
                    self.source_error = str(err) or type(err).__name__
                    self._stop.wait(self.reopen_s)
                    continue
            t_read = time.monotonic()
            try:
                frame = source.read(self.read_timeout_s)
            except Exception as err:  # noqa: BLE001
                self.stats.errors += 1
                self.source_error = f"read failed: {err}"
                log.warning("camera read failed (%s); reopening", err)
                try:
                    source.close()
                except Exception:  # noqa: BLE001
                    pass
                source = None
                self._stop.wait(self.reopen_s)
                continue
            if frame is None:
                self._back_off(time.monotonic() - t_read)
                continue
            self._quick_nones = 0
            try:
                self._process(frame)
            except Exception:  # noqa: BLE001 - one bad frame must not end the camera
                self.stats.errors += 1
                log.exception("camera: processing a frame failed")
        if source is not None:
            try:
                source.close()
            except Exception:  # noqa: BLE001
                pass

    def _back_off(self, read_took_s: float) -> None:
        """A read that came back empty at once, again and again, is a source that cannot give
        frames right now (a camera server that closes or refuses every connection: the reader
        reconnects on each call).  Without a pause this thread would spin thousands of reconnects
        a second and take the CPU the control loop needs.  After QUICK_NONES_BEFORE_BACKOFF such
        reads in a row, wait 10 ms, doubling to ``reopen_s``; the first frame resets it.  An
        occasional dropped frame (one quick None) costs nothing."""
        if read_took_s >= min(QUICK_READ_S, 0.5 * self.read_timeout_s):
            self._quick_nones = 0  # it waited (for a frame it then refused, or for none): not spinning
            return
        self._quick_nones += 1
        if self._quick_nones < QUICK_NONES_BEFORE_BACKOFF:
            return
        self.stats.backoffs += 1
        k = self._quick_nones - QUICK_NONES_BEFORE_BACKOFF
        self._stop.wait(min(self.reopen_s, 0.01 * (2.0 ** min(k, 10))))

    def _process(self, frame: Any) -> None:
        self.last_t_read_s = self.clock()
        fid = int(getattr(frame, "frame_id", 0))
        t_cap = float(frame.t_capture_s)
        if not math.isfinite(t_cap) or t_cap > self.clock() + 0.2:
            # A NaN or future stamp would poison _last_t and turn the stale check off for good.
            self.stats.stale += 1
            return
        if self._last_t is not None and t_cap <= self._last_t:
            self.stats.stale += 1
            return
        if self._last_id is not None and fid > self._last_id + 1:
            self.stats.dropped += fid - self._last_id - 1
        self._last_id = fid if self._last_id is None else max(self._last_id, fid)
        self._last_t = t_cap
        img = getattr(frame, "image", None)
        if isinstance(img, np.ndarray) and img.ndim == 2 and img.size:
            sig = zlib.crc32(np.ascontiguousarray(img[::7, ::5]).data)
            if sig == self._last_sig:
                self.stats.frozen += 1
                return
            self._last_sig = sig
        if self.clock() - t_cap > self.max_age_s:
            # Behind (a loaded CPU, a slow detector): frames queued in the socket would each be
            # processed later than the last.  Skip the old ones; the newest is read next.
            self.stats.too_old += 1
            return
        core = self.core()
        R = pred = None
        if core is not None:
            with self.core_lock:
                R = core.attitude_at(t_cap)
                pred = core.predict_p_rel_q0(t_cap)
        if R is None:
            self.stats.no_attitude += 1
        t0 = time.perf_counter()
        tracker = self._tracker_obj()
        result = tracker.process(frame, R, pred)
        self.stats.process_ms_last = (time.perf_counter() - t0) * 1e3
        tstats = getattr(tracker, "stats", None)
        self.stats.rejected_tags = int(getattr(tstats, "rejected", 0) or 0)
        self.stats.frames += 1
        if type(result).__name__ == "PadObservation":
            self.stats.detections += 1
        else:
            self.stats.misses += 1
        t_done = self.clock()
        self.stats.t_last_frame_s = t_done
        if core is not None and result is not None:
            self.deliver(result, frame, t_done)
