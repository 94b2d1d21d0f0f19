"""companion.control_clock: a frame's measurement steps the core at once; the period stays bounded."""

import asyncio
import time

import pytest

from companion.control_clock import ControlLoop, StepClock

P = 0.02  # 50 Hz
GAP = 0.004


def run(sc: StepClock, events: list[tuple[float, str]], t_end: float) -> list[tuple[float, bool]]:
    """Drive a StepClock in simulated time: kicks at given times; returns (t, measured) of each step."""
    steps: list[tuple[float, bool]] = []
    kicks = sorted(t for t, k in events if k == "kick")
    t = 0.0
    while t < t_end:
        due = sc.due(t)
        nxt_kick = next((k for k in kicks if k > t), None)
        if nxt_kick is not None and nxt_kick < due.t_s:
            t = nxt_kick
            sc.kick(t)
            kicks.remove(nxt_kick)
            continue
        t = max(t, due.t_s)
        steps.append((t, due.measured))
        sc.stepped(due, t)
    return steps


def test_a_measurement_is_stepped_at_once_and_ticks_fill_the_gaps():
    sc = StepClock(P, GAP)
    frames = [0.033 * k + 0.005 for k in range(1, 30)]  # 30 Hz camera, results arriving between ticks
    steps = run(sc, [(t, "kick") for t in frames], 1.0)
    times = [t for t, _ in steps]
    for tf in frames:  # every frame steps the core within the min gap (never waits for a tick)
        assert any(0.0 <= t - tf <= GAP + 1e-12 for t, m in steps if m), tf
    gaps = [b - a for a, b in zip(times, times[1:])]
    assert min(gaps) >= GAP - 1e-12  # never two setpoints closer than the minimum
    assert max(gaps) <= P + 1e-12  # never a gap longer than the period


def test_a_burst_of_measurements_does_not_become_a_burst_of_steps():
    sc = StepClock(P, GAP)
    steps = run(sc, [(0.1 + 0.0005 * k, "kick") for k in range(20)], 0.2)
    times = [t for t, _ in steps]
    assert min(b - a for a, b in zip(times, times[1:])) >= GAP - 1e-12


def test_without_measurements_it_is_a_fixed_rate_tick_without_drift():
    sc = StepClock(P, GAP)
    t, n = 0.0, 0
    for _ in range(500):  # each wake-up 1 ms late: the rate must not drop to 1 / 21 ms
        due = sc.due(t)
        t = max(t, due.t_s) + 0.001
        sc.stepped(due, t)
        n += 1
    assert t == pytest.approx(499 * P + 0.001, abs=1e-9)  # the 500th step: 499 periods after the first


def test_after_a_stall_it_restarts_from_now_without_catch_up_steps():
    sc = StepClock(P, GAP)
    due = sc.due(0.0)
    sc.stepped(due, 0.0)
    due = sc.due(0.5)  # the process was not scheduled for half a second
    assert due.t_s == pytest.approx(P)
    sc.stepped(due, 0.5)
    assert sc.due(0.5).t_s == pytest.approx(0.5 + P)


def test_bad_periods_are_refused_with_the_value():
    with pytest.raises(ValueError, match="period"):
        StepClock(0.0, 0.0)
    with pytest.raises(ValueError, match="min_gap_s"):
        StepClock(P, 2 * P)


def test_control_loop_on_asyncio_steps_on_kick_and_reports_a_stall_as_late():
    calls: list[tuple[float, float, bool]] = []

    async def main() -> None:
        loop = ControlLoop(time.monotonic, 0.3, 0.01, lambda t, late, m: calls.append((t, late, m)))
        task = asyncio.ensure_future(loop.run())
        await asyncio.sleep(0.075)  # one tick at ~0, the next at ~0.3
        t_kick = time.monotonic()
        loop.kick()
        while not any(c[2] for c in calls) and time.monotonic() - t_kick < 1.0:
            await asyncio.sleep(0.001)
        kicked = [c for c in calls if c[2]]
        assert kicked and kicked[0][0] - t_kick < 0.1  # stepped at once, not at the next tick (0.225 s on)
        time.sleep(0.5)  # the loop stalls (blocked): the next step must say it is late
        await asyncio.sleep(0.001)
        task.cancel()
        await asyncio.gather(task, return_exceptions=True)

    asyncio.run(main())
    assert any(late > 0.15 for _t, late, _m in calls)


def test_control_loop_survives_a_failing_step():
    n = [0]

    def step(t: float, late: float, m: bool) -> None:
        n[0] += 1
        raise RuntimeError("bug in one step")

    async def main() -> None:
        task = asyncio.ensure_future(ControlLoop(time.monotonic, 0.01, 0.0, step).run())
        t_end = time.monotonic() + 3.0  # a loaded machine may run fewer steps than the clock says
        while n[0] < 3 and time.monotonic() < t_end:
            await asyncio.sleep(0.01)
        task.cancel()
        await asyncio.gather(task, return_exceptions=True)

    asyncio.run(main())
    assert n[0] >= 3
