"""A wall clock that steps on a signal, for one process only (scripts/faults.py's clock_step case).

Python imports ``sitecustomize`` at start-up from the first directory on ``sys.path`` that has one,
so ``PYTHONPATH=scripts/fake_clock python -m companion ...`` runs the daemon with this in front of
it.  It does nothing unless ``PRECLAND_FAKE_CLOCK=1`` is set too.  Then each ``SIGUSR1`` moves the
process's wall clock by the next offset of ``PRECLAND_FAKE_CLOCK_STEPS_S`` (comma-separated
seconds, default ``3600,-7200``: one hour ahead, then one hour behind the real clock), as an NTP
step or an operator's ``date -s`` would, and says so on stderr.

What moves: ``time.time``, ``time.time_ns``, ``time.gmtime`` / ``time.localtime`` / ``time.ctime`` /
``time.strftime`` without an explicit time, ``datetime.datetime.now`` / ``utcnow`` / ``today``,
``datetime.date.today``.  The monotonic clocks (``time.monotonic``, ``perf_counter``, what asyncio
and every timeout use) do not: a real clock step does not move CLOCK_MONOTONIC either.  Without
root the real clock cannot be stepped, and stepping it would disturb every other process.
"""

from __future__ import annotations

import os

if os.environ.get("PRECLAND_FAKE_CLOCK") == "1":
    import datetime as _dt
    import signal as _signal
    import sys as _sys
    import time as _time

    _steps = [float(s) for s in os.environ.get("PRECLAND_FAKE_CLOCK_STEPS_S", "3600,-7200").split(",") if s.strip()]
    _offset_s = [0.0]
    _real_time, _real_time_ns = _time.time, _time.time_ns
    _real_gmtime, _real_localtime, _real_ctime, _real_strftime = _time.gmtime, _time.localtime, _time.ctime, _time.strftime

    def time() -> float:  # noqa: D103 - the stdlib's signature
        return _real_time() + _offset_s[0]

    def time_ns() -> int:
        return _real_time_ns() + int(_offset_s[0] * 1e9)

    def gmtime(secs=None):  # noqa: ANN001, ANN202
        return _real_gmtime(time() if secs is None else secs)

    def localtime(secs=None):  # noqa: ANN001, ANN202
        return _real_localtime(time() if secs is None else secs)

    def ctime(secs=None):  # noqa: ANN001, ANN202
        return _real_ctime(time() if secs is None else secs)

    def strftime(fmt, t=None):  # noqa: ANN001, ANN202
        return _real_strftime(fmt, localtime() if t is None else t)

    class _Plain:
        """A callable that is not a function, so a class attribute holding it is not bound as a
        method (logging.Formatter.converter = time.localtime), as the builtins it replaces."""

        def __init__(self, fn) -> None:  # noqa: ANN001
            self.fn = fn

        def __call__(self, *a):  # noqa: ANN002, ANN204
            return self.fn(*a)

    _time.time, _time.time_ns = _Plain(time), _Plain(time_ns)
    _time.gmtime, _time.localtime = _Plain(gmtime), _Plain(localtime)
    _time.ctime, _time.strftime = _Plain(ctime), _Plain(strftime)

    class _DateTime(_dt.datetime):
        @classmethod
        def now(cls, tz=None):  # noqa: ANN001, ANN206
            return _dt.datetime.fromtimestamp(time(), tz)

        @classmethod
        def utcnow(cls):  # noqa: ANN206
            return _dt.datetime.fromtimestamp(time(), _dt.timezone.utc).replace(tzinfo=None)

        @classmethod
        def today(cls):  # noqa: ANN206
            return _dt.datetime.fromtimestamp(time())

    class _Date(_dt.date):
        @classmethod
        def today(cls):  # noqa: ANN206
            return _dt.date.fromtimestamp(time())

    _dt.datetime, _dt.date = _DateTime, _Date

    def _step(_signum, _frame) -> None:  # noqa: ANN001
        if not _steps:
            return
        d = _steps.pop(0)
        _offset_s[0] += d
        print(f"FAKE_CLOCK stepped {d:+.0f} s: wall clock now {_offset_s[0]:+.0f} s from the real one "
              f"(time.time() = {time():.0f})", file=_sys.stderr, flush=True)

    _signal.signal(_signal.SIGUSR1, _step)
