"""TIMESYNC: offset and drift converge; nothing is trusted before; jumps restart it."""

from __future__ import annotations

import numpy as np
import pytest

from companion.timesync import TimeSync


class FakeAutopilot:
    """Remote clock = (1 + drift) * local + offset0; one-way delays random."""

    def __init__(self, offset0: float, drift_ppm: float, rng: np.random.Generator, delay_s: float = 0.002, jitter_s: float = 0.003) -> None:
        self.offset0, self.drift = offset0, drift_ppm * 1e-6
        self.rng, self.delay, self.jitter = rng, delay_s, jitter_s

    def remote(self, t_local: float) -> float:
        return t_local * (1.0 + self.drift) + self.offset0

    def one_way(self) -> float:
        return self.delay + abs(self.rng.normal(0.0, self.jitter))


def exchange(ts: TimeSync, ap: FakeAutopilot, t: float) -> float:
    tc1, ts1 = ts.request(t)
    assert tc1 == 0
    t_at_ap = t + ap.one_way()
    t_back = t_at_ap + ap.one_way()
    reply = ts.on_timesync(t_back, int(ap.remote(t_at_ap) * 1e9), ts1)
    assert reply is None
    return t_back


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_converges_with_offset_and_drift(seed: int) -> None:
    rng = np.random.default_rng(seed)
    ap = FakeAutopilot(offset0=-1234.5678, drift_ppm=80.0, rng=rng)
    ts = TimeSync(max_rtt_s=0.05, min_samples=5, converged_sigma_s=0.002)
    t = 1000.0
    assert ts.to_local(5.0) is None  # not trusted before any sample
    for i in range(600):  # 5 Hz for two minutes
        exchange(ts, ap, t)
        if i < 4:
            assert not ts.converged
        t += 0.2
    assert ts.converged
    st = ts.status()
    assert st.drift_ppm == pytest.approx(80.0, abs=15.0)
    # Map a remote stamp back: error well under a millisecond (symmetric delays on average).
    for t_q in (t - 50.0, t - 1.0, t):
        r = ap.remote(t_q)
        assert ts.to_local(r) == pytest.approx(t_q, abs=5e-4)
        assert ts.to_remote(t_q) == pytest.approx(r, abs=5e-4)


def test_ignores_slow_round_trips_and_answers_requests() -> None:
    ts = TimeSync(max_rtt_s=0.05)
    # Our request answered 0.2 s later (queued): rejected.
    _, ts1 = ts.request(10.0)
    assert ts.on_timesync(10.2, 123_000_000_000, ts1) is None
    assert ts.status().rejected == 1 and ts.status().samples == 0
    # The autopilot asks us: answer with our clock and echo its ts1.
    assert ts.on_timesync(10.5, 0, 777) == (10_500_000_000, 777)


def test_offset_jump_restarts_and_distrusts() -> None:
    rng = np.random.default_rng(7)
    ap = FakeAutopilot(offset0=50.0, drift_ppm=0.0, rng=rng)
    ts = TimeSync(min_samples=5, reset_jump_s=1.0)
    t = 0.0
    for _ in range(20):
        exchange(ts, ap, t)
        t += 0.2
    assert ts.converged
    ap.offset0 = -t + 0.5  # the autopilot rebooted: its boot clock restarts near zero
    exchange(ts, ap, t)
    assert ts.status().resets == 1
    assert not ts.converged  # one sample after the restart is not enough to trust it
    for _ in range(10):
        t += 0.2
        exchange(ts, ap, t)
    assert ts.converged
    assert ts.to_local(ap.remote(t)) == pytest.approx(t, abs=2e-3)


def test_a_lone_outlier_is_ignored_and_a_step_is_followed_while_converged() -> None:
    rng = np.random.default_rng(11)
    ap = FakeAutopilot(offset0=20.0, drift_ppm=0.0, rng=rng, delay_s=0.0005, jitter_s=0.0002)
    ts = TimeSync(min_samples=5)
    t = 100.0
    for _ in range(200):
        exchange(ts, ap, t)
        t += 0.2
    base = ts.offset_at(t)
    # One answer whose remote read is 40 ms off (held up one way): no effect.
    _, ts1 = ts.request(t)
    ts.on_timesync(t + 0.001, int((ap.remote(t) + 0.040) * 1e9), ts1)
    assert ts.offset_at(t) == pytest.approx(base, abs=1e-4)
    # The remote clock slips 0.3 s behind (a starved simulator): followed within 3 samples, still converged.
    ap.offset0 -= 0.3
    for _ in range(3):
        t += 0.2
        exchange(ts, ap, t)
        assert ts.converged
    assert ts.status().steps == 1 and ts.status().resets == 0
    assert ts.to_local(ap.remote(t)) == pytest.approx(t, abs=2e-3)
