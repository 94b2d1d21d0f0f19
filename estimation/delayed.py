"""Delayed ("out-of-sequence") fusion by replay from a short history.

Camera measurements reach the estimator tens to hundreds of milliseconds
after the exposure (thesis 4.2.3 tunes a fixed camera delay by hand).  Fusing
such a measurement as if it were current biases the estimate by the motion
during the delay.  ArduPilot's AC_PrecLand avoids that by running its
PosVelEKF on lagged inertial data and adding the inertial delta back; here we
do the exact equivalent for a linear filter: every prediction step stores its
inputs and the state it started from, and a measurement stamped ``t_capture``
rewinds to the stored state at that instant, fuses, and re-propagates the
stored inputs up to "now".  On-time measurements need no replay.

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
time propagate the filter to them first with the last input held.
"""

from __future__ import annotations

from collections import deque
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
class _Step:
    t0: float
    t1: float
    u: Any
    x0: np.ndarray | None
    P0: np.ndarray | None


@dataclass(frozen=True)
class FuseStatus:
    status: str  # "accepted", "rejected", "too_old"
    info: Any = None
    replayed_steps: int = 0

    @property
    def accepted(self) -> bool:
        return self.status == "accepted"


class DelayedFusion:
    """History buffer + replay for a linear(ised) filter; see module docstring."""

    def __init__(self, step_fn: StepFn, horizon_s: float) -> None:
        if not horizon_s > 0.0:
            raise ValueError(f"DelayedFusion: horizon_s must be > 0, got {horizon_s}")
        self._step_fn = step_fn
        self.horizon_s = float(horizon_s)
        self.reset()

    def reset(self) -> None:
        self.t: float | None = None
        self.x: np.ndarray | None = None
        self.P: np.ndarray | None = None
        self.last_u: Any = None
        self._steps: deque[_Step] = deque()
        self.n_out_of_order_inputs = 0

    def set_state(self, x: np.ndarray | None, P: np.ndarray | None) -> None:
        """Overwrite the current state (e.g. a re-initialisation); history kept for inputs."""
        self.x = None if x is None else np.array(x, dtype=float)
        self.P = None if P is None else np.array(P, dtype=float)
        # Older snapshots belong to a different estimate: forget them so no
        # late measurement is fused into a state it does not belong to.
        for st in self._steps:
            st.x0 = None
            st.P0 = None

    def propagate(self, t_s: float, u: Any) -> None:
        """Advance to ``t_s`` with input ``u`` held over (t, t_s]."""
        t_s = float(t_s)
        if not np.isfinite(t_s):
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
        self._steps.append(
            _Step(self.t, t_s, u, None if self.x is None else self.x, None if self.P is None else self.P)
        )
        if self.x is not None:
            self.x, self.P = self._step_fn(self.x, self.P, dt, u)
        self.t = t_s
        cutoff = t_s - self.horizon_s
        while self._steps and self._steps[0].t1 < cutoff:
            self._steps.popleft()

    def peek(self, t_s: float) -> tuple[np.ndarray | None, np.ndarray | None]:
        """State predicted to ``t_s`` (>= t) with the last input held; nothing changes."""
        if self.x is None or self.t is None:
            return None, None
        dt = float(t_s) - self.t
        if dt <= _EPS_S:
            return self.x.copy(), self.P.copy()
        return self._step_fn(self.x, self.P, dt, self.last_u)

    def fuse_at(self, t_capture_s: float, update_fn: UpdateFn) -> FuseStatus:
        """Fuse a measurement taken at ``t_capture_s``; replays history if it is late."""
        tc = float(t_capture_s)
        if self.t is None:
            self.t = tc
        if tc >= self.t - _EPS_S:
            if tc > self.t + _EPS_S:
                self.propagate(tc, self.last_u)
            x, P, ok, info = update_fn(self.x, self.P)
            if ok:
                self.x, self.P = x, P
                return FuseStatus("accepted", info)
            return FuseStatus("rejected", info)

        # Late: find the stored step whose interval contains the capture time.
        k = None
        for i in range(len(self._steps) - 1, -1, -1):
            if self._steps[i].t0 <= tc + _EPS_S:
                k = i
                break
        if k is None:
            return FuseStatus("too_old")
        st = self._steps[k]
        if self.x is not None and st.x0 is None:
            return FuseStatus("too_old", "measurement predates the current estimate")

        saved = (self.t, self.x, self.P, self.last_u, deque(self._steps))
        tail = list(self._steps)[k:]
        while len(self._steps) > k:
            self._steps.pop()
        self.t, self.x, self.P = st.t0, st.x0, st.P0
        self.propagate(tc, st.u)
        x, P, ok, info = update_fn(self.x, self.P)
        if not ok:
            self.t, self.x, self.P, self.last_u, self._steps = saved
            return FuseStatus("rejected", info)
        self.x, self.P = x, P
        self.propagate(st.t1, st.u)
        for s in tail[1:]:
            self.propagate(s.t1, s.u)
        self.last_u = saved[3]
        return FuseStatus("accepted", info, replayed_steps=len(tail))
