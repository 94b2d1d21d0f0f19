"""Attitude history: the autopilot's attitude at any recent instant, by slerp (thesis 4.2.3).

The thesis matched each image to "the attitude estimate closest to
t_capture" (4.13) with a hand-tuned delay; here every ATTITUDE_QUATERNION
sample (already mapped to the companion clock) goes into a ring buffer and a
frame's attitude is interpolated at its capture time.  Outside the buffer
(older than the oldest sample, or newer than the newest by more than
``max_hold_s``) the answer is ``None`` and the miss is counted: a frame is
never compensated with the wrong attitude.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from .measurements import AttitudeSample
from .rotations import quat_to_matrix


@dataclass
class AttitudeHistoryStats:
    added: int = 0
    rejected_out_of_order: int = 0
    rejected_bad: int = 0
    hits: int = 0
    miss_too_old: int = 0
    miss_too_new: int = 0
    miss_gap: int = 0
    resets: int = 0


class AttitudeHistory:
    """Ring buffer of (t_s, quaternion). ``at(t_s) -> Rotation | None`` (``matrix_at`` / ``quat_at``: the same, unwrapped)."""

    def __init__(self, capacity: int = 1024, max_hold_s: float = 0.0, max_gap_s: float = 0.5) -> None:
        if capacity < 2:
            raise ValueError("AttitudeHistory capacity must be >= 2")
        self._t = np.full(capacity, np.nan)
        self._q = np.zeros((capacity, 4))
        self._n = 0
        self._head = 0  # next write index
        self.capacity = capacity
        self.max_hold_s = float(max_hold_s)
        self.max_gap_s = float(max_gap_s)
        self.stats = AttitudeHistoryStats()
        # A lone sample stamped in the future (a corrupt time_boot_ms) would make every later,
        # correct sample "out of order" for good; this many rejects in a row, all older than
        # the newest by more than max_gap_s, mean the newest was the bad one: start afresh.
        self.reset_after = 5
        self._stale_run = 0

    def __len__(self) -> int:
        return self._n

    def add(self, sample: AttitudeSample) -> bool:
        return self.add_rotation(sample.t_s, sample.R_e_q)

    def add_rotation(self, t_s: float, R_e_q: Rotation) -> bool:
        """Append; samples not strictly newer than the newest are rejected (counted)."""
        t = float(t_s)
        q = np.asarray(R_e_q.as_quat(), dtype=float)
        if not math.isfinite(t) or not np.isfinite(q).all():
            self.stats.rejected_bad += 1
            return False
        if self._n and t <= self.newest_s:
            self.stats.rejected_out_of_order += 1
            if self.newest_s - t > self.max_gap_s:
                self._stale_run += 1
                if self._stale_run >= self.reset_after:
                    self.clear()
                    self.stats.resets += 1
                    return self.add_rotation(t, R_e_q)
            return False
        self._stale_run = 0
        if self._n:  # keep successive quaternions in one hemisphere so slerp takes the short way
            prev = self._q[(self._head - 1) % self.capacity]
            if float(prev @ q) < 0.0:
                q = -q
        self._t[self._head] = t
        self._q[self._head] = q
        self._head = (self._head + 1) % self.capacity
        self._n = min(self._n + 1, self.capacity)
        self.stats.added += 1
        return True

    def clear(self) -> None:
        self._t[:] = np.nan
        self._n = 0
        self._head = 0
        self._stale_run = 0

    @property
    def oldest_s(self) -> float:
        return float(self._t[(self._head - self._n) % self.capacity]) if self._n else math.nan

    @property
    def newest_s(self) -> float:
        return float(self._t[(self._head - 1) % self.capacity]) if self._n else math.nan

    def latest(self) -> tuple[float, Rotation] | None:
        """The newest sample (time, attitude): what a naive pipeline would use. None when empty."""
        if not self._n:
            return None
        i = (self._head - 1) % self.capacity
        return float(self._t[i]), Rotation.from_quat(self._q[i])

    def at(self, t_s: float) -> Rotation | None:
        """Attitude R_e_q at ``t_s`` (slerp between neighbours), or None outside the buffer."""
        q = self.quat_at(t_s)
        return None if q is None else Rotation.from_quat(q)

    def matrix_at(self, t_s: float) -> np.ndarray | None:
        """As :meth:`at`, as the 3x3 matrix of R_e_q: the IMU-rate fast path (no scipy Rotation is built)."""
        q = self.quat_at(t_s)
        return None if q is None else quat_to_matrix(q)

    def quat_at(self, t_s: float) -> np.ndarray | None:
        """As :meth:`at`, as a quaternion (x, y, z, w); the hits / misses are counted here."""
        t = float(t_s)
        if self._n == 0 or not math.isfinite(t):
            self.stats.miss_too_old += 1
            return None
        if t < self.oldest_s:
            self.stats.miss_too_old += 1
            return None
        newest = self.newest_s
        if t >= newest:
            if t - newest <= self.max_hold_s:
                self.stats.hits += 1
                return self._q[(self._head - 1) % self.capacity].copy()
            self.stats.miss_too_new += 1
            return None
        i1 = self._index_after(t)  # ring index of the first sample newer than t; the one before is <= t
        i0 = (i1 - 1) % self.capacity
        t0, t1 = self._t[i0], self._t[i1]
        if t1 - t0 > self.max_gap_s:
            self.stats.miss_gap += 1
            return None
        self.stats.hits += 1
        return _slerp(self._q[i0], self._q[i1], (t - t0) / (t1 - t0))

    def _index_after(self, t: float) -> int:
        """Ring index of the oldest sample stamped after ``t`` (oldest_s <= t < newest_s).

        Searches the one or two contiguous runs of the ring in place: copying the
        buffer into time order on every query cost more than the interpolation.
        """
        cap, start = self.capacity, (self._head - self._n) % self.capacity
        if start + self._n <= cap or t < self._t[cap - 1]:  # in the run [start, end of buffer)
            stop = min(start + self._n, cap)
            return start + int(np.searchsorted(self._t[start:stop], t, side="right"))
        return int(np.searchsorted(self._t[: self._head], t, side="right"))  # in the wrapped run [0, head)


def _slerp(q0: np.ndarray, q1: np.ndarray, a: float) -> np.ndarray:
    d = float(np.clip(q0 @ q1, -1.0, 1.0))
    if d < 0.0:
        q1, d = -q1, -d
    if d > 0.9995:  # nearly equal: normalized lerp is exact enough and avoids 0/0
        q = q0 + a * (q1 - q0)
        return q / np.linalg.norm(q)
    th = math.acos(d)
    s = math.sin(th)
    return (math.sin((1 - a) * th) / s) * q0 + (math.sin(a * th) / s) * q1
