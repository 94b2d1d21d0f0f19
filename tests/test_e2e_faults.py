"""The quick cases of the fault matrix (scripts/faults.py) as tests: real-time landings of separate
processes (sitl, daemon, gcs) through the fault proxies; each must end landed or held with its reason,
with a complete flight record that scripts/replay reproduces."""

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
import faults  # noqa: E402

CASES = {c.name: c for c in faults.CASES}


def _run(tmp_path, name, flavour="px4"):
    # nice -5 like the other e2e tests, not the unit's SCHED_FIFO: on a 2-core CI machine a real-time
    # process that falls behind would starve the pytest workers beside it.
    r = faults.run_case(CASES[name], flavour, 1, tmp_path / name, fuzz_n=None, priority="nice")
    if r.outcome.startswith("not run"):
        pytest.fail(f"{name}: the landing never started: {r.outcome}")
    return r


@pytest.mark.parametrize("name", ["loss_10", "dup_reorder"])
def test_random_link_faults_end_safely_with_a_complete_record(tmp_path, name):
    r = _run(tmp_path, name)
    assert r.safe, r
    assert r.record_complete, r.replay
    assert r.proxy.get("lost", 0) + r.proxy.get("duplicated", 0) + r.proxy.get("reordered", 0) > 50, r.proxy


def test_two_seconds_of_total_loss_mid_descent_is_held_with_the_reason(tmp_path):
    r = _run(tmp_path, "burst_2s")
    if not r.triggered:
        pytest.fail(f"the landing ended before DESCENT, so the burst never came: {r.outcome}")
    assert r.outcome.startswith("held"), r  # 2 s without attitude: never continued blind
    assert "stale" in (r.end_reason or ""), r.end_reason
    assert r.record_complete, r.replay
