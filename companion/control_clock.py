"""When the landing core is stepped: as a frame's measurement arrives, else on the control period.

The thesis's loop steps the controller at a fixed rate and uses whatever measurement has
arrived by then (3.4, Fig. 3.1); a frame therefore waits for the next tick, up to one control
period (20 ms at 50 Hz) on top of its detection time.  Here a measurement *kicks* the loop: the
core is stepped as soon as the measurement has been fed, so the setpoint that uses a frame goes
out within its detection time plus the step.  The control period stays bounded both ways:

- never two steps closer than ``min_gap_s``: a kick (or a tick catching up after a late
  wake-up) that comes sooner is deferred to ``t_last + min_gap_s`` (an autopilot need not see setpoints faster than its own loop, and a
  burst of measurements must not turn into a burst of steps);
- never a gap longer than ``period_s``: with no measurement, the step comes ``period_s`` after
  the last one (the timer restarts at every step, so a kick does not leave a long gap behind it).

:class:`StepClock` is the pure rule (handed times, no clock of its own: tested without a loop);
:class:`ControlLoop` runs it on an asyncio loop for the daemon and for
``scripts/bench_latency.py`` (the same code in both, so the bench measures the daemon's schedule).
"""

from __future__ import annotations

import asyncio
import logging
import math
from dataclasses import dataclass
from typing import Callable

log = logging.getLogger("precland.daemon")

@dataclass(frozen=True)
class StepDue:
    """The next step: its time on the caller's clock and whether a measurement asked for it."""

    t_s: float
    measured: bool


class StepClock:
    """The step schedule: ``kick(t)`` when a measurement arrives, ``due()`` for the next step,
    ``stepped(due, t)`` once it ran."""

    def __init__(self, period_s: float, min_gap_s: float) -> None:
        if not (period_s > 0.0 and math.isfinite(period_s)):
            raise ValueError(f"control period {period_s!r} s: expected a finite period > 0")
        if not (0.0 <= min_gap_s <= period_s):
            raise ValueError(f"min_gap_s {min_gap_s!r}: expected 0 <= min_gap_s <= period_s ({period_s})")
        self.period_s = float(period_s)
        self.min_gap_s = float(min_gap_s)
        self.t_last_s: float | None = None  # the tick reference: the last tick's deadline, or the last kicked step
        self.t_prev_s: float | None = None  # when the last step really ran (the minimum gap counts from it)
        self.t_kick_s: float | None = None  # the oldest measurement not yet used by a step

    def kick(self, t_s: float) -> None:
        if self.t_kick_s is None:
            self.t_kick_s = t_s

    def due(self, now_s: float) -> StepDue:
        if self.t_last_s is None or self.t_prev_s is None:
            return StepDue(now_s, self.t_kick_s is not None)
        tick = self.t_last_s + self.period_s
        earliest = self.t_prev_s + self.min_gap_s
        if self.t_kick_s is not None:
            t_m = max(self.t_kick_s, earliest)
            if t_m <= tick:
                return StepDue(t_m, True)
        return StepDue(max(tick, earliest), False)

    def stepped(self, due: StepDue, t_s: float) -> None:
        """A step ran at ``t_s`` for ``due``.  A kicked step restarts the tick timer (no gap over a
        period after it).  On the tick path the next tick is counted from the deadline, not from
        ``t_s``: a late wake-up is caught up by the next tick (``min_gap_s`` later at the soonest),
        so a loaded machine keeps the rate; after a stall of more than two periods it restarts from
        ``t_s`` (no burst of catch-up steps for a stall)."""
        self.t_prev_s = t_s
        if due.measured or t_s - due.t_s > 2.0 * self.period_s:
            self.t_last_s = t_s
        else:
            self.t_last_s = due.t_s
        self.t_kick_s = None


class ControlLoop:
    """Runs ``step(t_s, late_s, measured)`` on a :class:`StepClock` schedule on the running loop.

    ``kick()`` must be called on the loop thread (the camera worker reaches it through
    ``call_soon_threadsafe``).  ``late_s`` is how long after its due time the step started (for a
    kicked step, or how far past the tick it replaces, whichever is more)."""

    def __init__(self, clock: Callable[[], float], period_s: float, min_gap_s: float,
                 step: Callable[[float, float, bool], None]) -> None:
        self.clock = clock
        self.sched = StepClock(period_s, min_gap_s)
        self.step = step
        self._wake: asyncio.Future | None = None
        self.steps = 0
        self.measured_steps = 0

    def kick(self) -> None:
        self.sched.kick(self.clock())
        w = self._wake
        if w is not None and not w.done():
            w.set_result(None)

    async def run(self) -> None:
        loop = asyncio.get_running_loop()
        while True:
            now = self.clock()
            due = self.sched.due(now)
            if due.t_s > now:
                fut = loop.create_future()
                self._wake = fut
                handle = loop.call_later(due.t_s - now, _resolve, fut)
                try:
                    await fut
                finally:
                    handle.cancel()
                    self._wake = None
                continue  # a kick may have moved the due time: look again
            # Lateness against the tick the step stands in for: a kick right after a stall (the
            # process was not scheduled) is on time for its frame but a whole stall late for the
            # loop, and the session skips one step on that to drain the input queued meanwhile.
            tick = self.sched.t_last_s + self.sched.period_s if self.sched.t_last_s is not None else due.t_s
            late = max(now - due.t_s, now - tick)
            try:
                self.step(now, late, due.measured)
            except Exception:  # noqa: BLE001 - one failed step must not end the control loop
                log.exception("control step failed")
            finally:
                self.sched.stepped(due, now)
                self.steps += 1
                self.measured_steps += due.measured


def _resolve(fut: asyncio.Future) -> None:
    if not fut.done():
        fut.set_result(None)
