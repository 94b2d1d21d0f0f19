"""Delayed ("out-of-sequence") fusion by replay from a short history.

Camera measurements reach the estimator tens to hundreds of milliseconds
after the exposure (thesis 4.2.3 tunes a fixed camera delay by hand).  Fusing
such a measurement as if it were current biases the estimate by the motion
during the delay.  ArduPilot's AC_PrecLand avoids that by running its
PosVelEKF on lagged inertial data and adding the inertial delta back; here we
do the exact equivalent for a linear filter: every prediction step (with its
inputs) and every measurement update (as a closure) is stored with the state
it started from; a measurement stamped ``t_capture`` rewinds to the stored
state at that instant, fuses, and replays the later steps *and the later
updates* (other sensors fused on time meanwhile) up to "now".  The result is
exactly what an in-order filter would have computed.  On-time measurements
need no replay.

API summary
-----------
``DelayedFusion(step_fn, horizon_s)`` with
``step_fn(x, P, dt, u) -> (x, P)`` (any model, inputs ``u`` opaque):

- ``propagate(t_s, u)``: advance to ``t_s`` holding input ``u`` over the interval.
- ``fuse_at(t_capture_s, update_fn) -> FuseStatus``: ``update_fn(x, P) ->
  (x, P, accepted, info)``; ``x`` is ``None`` when the filter is not yet
  initialised (``update_fn`` then initialises).  A rejected measurement
  leaves the current state exactly as it was (no replay is done).
- ``peek(t_s) -> (x, P)``: prediction to ``t_s`` with the last input, state untouched.
- ``x``, ``P``, ``t``, ``reset()``, ``set_state(x, P)``.

Measurements older than the horizon (or older than the initialisation) are
refused with status ``too_old``; measurements stamped ahead of the filter
time propagate the filter to them first with the last input held, unless
they lead it by more than ``max_lead_s`` (when given): those are refused with
status ``too_new``.  A filter propagated by an input stream (the IMU) must not
jump to a wrongly future-stamped measurement: every later input would then be
"older than the filter" and be dropped, freezing the estimate until the clock
caught up with the bad stamp.  A filter driven by its measurements alone
(no input stream) leaves ``max_lead_s`` unset.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

StepFn = Callable[[np.ndarray, np.ndarray, float, Any], "tuple[np.ndarray, np.ndarray]"]
UpdateFn = Callable[
    ["np.ndarray | None", "np.ndarray | None"],
    "tuple[np.ndarray | None, np.ndarray | None, bool, Any]",
]

_EPS_S = 1e-9


@dataclass
class _Event:
    kind: str  # "step" | "update"
    t0: float
    t1: float  # == t0 for updates
    u: Any
    fn: Any
    x0: np.ndarray | None  # state before the event
    P0: np.ndarray | None


@dataclass(frozen=True)
class FuseStatus:
    status: str  # "accepted", "rejected", "too_old", "too_new"
    info: Any = None
    replayed_steps: int = 0

    @property
    def accepted(self) -> bool:
        return self.status == "accepted"


class DelayedFusion:
    """History buffer + replay for a linear(ised) filter; see module docstring."""

    def __init__(self, step_fn: StepFn, horizon_s: float, max_lead_s: float | None = None) -> None:
        if not horizon_s > 0.0:
            raise ValueError(f"DelayedFusion: horizon_s must be > 0, got {horizon_s}")
        if max_lead_s is not None and not max_lead_s >= 0.0:
            raise ValueError(f"DelayedFusion: max_lead_s must be >= 0 or None, got {max_lead_s}")
        self._step_fn = step_fn
        self.horizon_s = float(horizon_s)
        self.max_lead_s = None if max_lead_s is None else float(max_lead_s)
        self.reset()

    def reset(self) -> None:
        self.t: float | None = None
        self.x: np.ndarray | None = None
        self.P: np.ndarray | None = None
        self.last_u: Any = None
        self._events: list[_Event] = []
        self.n_out_of_order_inputs = 0
        self._peek_memo: tuple | None = None

    def set_state(self, x: np.ndarray | None, P: np.ndarray | None) -> None:
        """Overwrite the current state (e.g. a re-initialisation)."""
        self.x = None if x is None else np.array(x, dtype=float)
        self.P = None if P is None else np.array(P, dtype=float)
        # Older snapshots belong to a different estimate: forget them so no
        # late measurement is fused into a state it does not belong to.
        self._events = []
        self._peek_memo = None

    # -- recording primitives ------------------------------------------------

    def _prune(self) -> None:
        cutoff = self.t - self.horizon_s
        k = 0
        while k < len(self._events) and self._events[k].t1 < cutoff:
            k += 1
        if k:
            del self._events[:k]

    def _do_step(self, t1: float, u: Any) -> None:
        self._events.append(_Event("step", self.t, t1, u, None, self.x, self.P))
        if self.x is not None:
            m = self._peek_memo
            if m is not None and m[0] == t1 and m[1] == self.t and m[2] is self.x and m[3] is self.P and m[4] is u:
                self.x, self.P = m[5], m[6]  # this very step was peeked (see peek)
            else:
                self.x, self.P = self._step_fn(self.x, self.P, t1 - self.t, u)
        self.t = t1

    def _do_update(self, fn: UpdateFn) -> tuple[bool, Any]:
        x, P, ok, info = fn(self.x, self.P)
        self._events.append(_Event("update", self.t, self.t, None, fn, self.x, self.P))
        if ok:
            self.x, self.P = x, P
        return ok, info

    # -- public --------------------------------------------------------------

    def propagate(self, t_s: float, u: Any) -> None:
        """Advance to ``t_s`` with input ``u`` held over (t, t_s]."""
        t_s = float(t_s)
        if not math.isfinite(t_s):
            raise ValueError(f"DelayedFusion.propagate: non-finite time {t_s}")
        if self.t is None:
            self.t = t_s
            self.last_u = u
            return
        dt = t_s - self.t
        if dt < -_EPS_S:
            # An input older than the filter time cannot be applied without
            # rewriting history; count it and keep the newest state.
            self.n_out_of_order_inputs += 1
            return
        self.last_u = u
        if dt <= _EPS_S:
            return
        self._do_step(t_s, u)
        self._prune()

    def peek(self, t_s: float) -> tuple[np.ndarray | None, np.ndarray | None]:
        """State predicted to ``t_s`` (>= t) with the last input held; nothing changes."""
        if self.x is None or self.t is None:
            return None, None
        t_s = float(t_s)
        dt = t_s - self.t
        if dt <= _EPS_S:
            return self.x.copy(), self.P.copy()
        # Remembered with what it was computed from (the state's identity: every step and update
        # makes new arrays): a frame's prediction at its capture time is, more often than not, the
        # very step its fusion then takes (propagate to the capture time with the same input), and
        # a repeated query of an unchanged filter is answered again.  Same function, same inputs:
        # the same bits.  Copies out, so a caller's changes cannot reach the memo.
        m = self._peek_memo
        if not (m is not None and m[0] == t_s and m[1] == self.t and m[2] is self.x and m[3] is self.P
                and m[4] is self.last_u):
            x, P = self._step_fn(self.x, self.P, dt, self.last_u)
            m = self._peek_memo = (t_s, self.t, self.x, self.P, self.last_u, x, P)
        return m[5].copy(), m[6].copy()

    def fuse_at(self, t_capture_s: float, update_fn: UpdateFn) -> FuseStatus:
        """Fuse a measurement taken at ``t_capture_s``; replays history if it is late.

        A rejected late measurement leaves everything as it was (it is not
        kept in the history, so later replays do not re-evaluate it).
        """
        tc = float(t_capture_s)
        if not math.isfinite(tc):
            return FuseStatus("too_old", "non-finite capture time")
        if self.t is None:
            self.t = tc
        if self.max_lead_s is not None and tc > self.t + self.max_lead_s:
            return FuseStatus("too_new", f"stamped {tc - self.t:.3f} s after the filter time (> {self.max_lead_s:g} s)")
        if tc >= self.t - _EPS_S:
            if tc > self.t + _EPS_S:
                self.propagate(tc, self.last_u)
            ok, info = self._do_update(update_fn)
            return FuseStatus("accepted" if ok else "rejected", info)

        # Late: the new update goes after every event that ends at or before tc.
        ev = self._events
        j = len(ev)
        while j > 0:
            e = ev[j - 1]
            ends_after = (e.t0 > tc + _EPS_S) if e.kind == "update" else (e.t1 > tc + _EPS_S)
            if not ends_after:
                break
            j -= 1
        if j == len(ev):  # cannot happen for tc < t, kept for safety
            return FuseStatus("too_old")
        first = ev[j]
        if first.t0 > tc + _EPS_S:
            return FuseStatus("too_old")
        if self.x is not None and first.x0 is None:
            return FuseStatus("too_old", "measurement predates the current estimate")

        saved = (self.t, self.x, self.P, self.last_u, list(ev))
        tail = ev[j:]
        del ev[j:]
        self.t, self.x, self.P = first.t0, first.x0, first.P0
        if first.kind == "step" and first.t0 < tc - _EPS_S:
            self._do_step(tc, first.u)
        ok, info = self._do_update(update_fn)
        if not ok:
            self.t, self.x, self.P, self.last_u, self._events = saved
            return FuseStatus("rejected", info)
        n_steps = 0
        for k, e in enumerate(tail):
            if e.kind == "step":
                if self.t < e.t1 - _EPS_S:
                    self._do_step(e.t1, e.u)
                n_steps += 1
            else:
                self._do_update(e.fn)
        self.last_u = saved[3]
        return FuseStatus("accepted", info, replayed_steps=n_steps)
