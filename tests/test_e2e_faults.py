"""The quick cases of the fault matrix (scripts/faults.py) as tests: real-time landings of separate
processes (sitl, daemon, gcs) through the fault proxies; each must end landed or held with its reason,
with a complete flight record that scripts/replay reproduces.

Real time on a shared machine: a case whose processes were not scheduled for ``faults.STALL_MS`` or
more (``Result.stall_ms``: the daemon's longest setpoint gap, the proxy's longest loop pass, sitl's
most behind the wall clock) was decided by the machine, not by its fault: a 1 s stall of the daemon
hands the vehicle to the autopilot's offboard-loss failsafe whatever the case.  Such a case is flown
once more, and only a failure of a flight that ran in real time (or of both) fails the test; the
message then names both.  A case that failed without a stall fails at once."""

import sys
import warnings
from pathlib import Path
from typing import Callable

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
import faults  # noqa: E402

CASES = {c.name: c for c in faults.CASES}

# One real-time landing at a time, with the other e2e landings: two at once on the CI machine's
# two cores is what stalls them.
pytestmark = [pytest.mark.e2e, pytest.mark.xdist_group("e2e_realtime")]


def _run(tmp_path, name, flavour="px4", priority="nice"):
    # nice -5 like the other e2e tests, not the unit's SCHED_FIFO: on a 2-core CI machine a real-time
    # process that falls behind would starve the pytest workers beside it.
    r = faults.run_case(CASES[name], flavour, 1, tmp_path / name, fuzz_n=None, priority=priority)
    if r.outcome.startswith("not run"):
        pytest.fail(f"{name}: the landing never started: {r.outcome}")
    return r


def _flown(tmp_path, name, check: Callable[[faults.Result], None], flavour="px4", priority="nice") -> faults.Result:
    """Fly the case and run ``check`` (asserts) on it; once more if it failed and the machine stalled it."""
    r, note = faults.checked_in_real_time(lambda d: _run(d, name, flavour, priority), tmp_path, check)
    if note:
        warnings.warn(f"{name}/{flavour}: {note}")
    return r


def _triggered(r):
    # an AssertionError, not pytest.fail: a stall can end a landing before DESCENT too
    assert r.triggered, f"the landing ended before DESCENT, so the fault never came: {r.outcome}"


@pytest.mark.parametrize("name", ["loss_10", "dup_reorder"])
def test_random_link_faults_end_safely_with_a_complete_record(tmp_path, name):
    def check(r):
        assert r.safe, r
        assert r.record_complete, r.replay
        assert r.proxy.get("lost", 0) + r.proxy.get("duplicated", 0) + r.proxy.get("reordered", 0) > 50, r.proxy

    _flown(tmp_path, name, check)


def test_two_seconds_of_total_loss_mid_descent_is_held_with_the_reason(tmp_path):
    def check(r):
        _triggered(r)
        assert r.outcome.startswith("held"), r  # 2 s without attitude: never continued blind
        assert "stale" in (r.end_reason or ""), r.end_reason
        assert r.record_complete, r.replay

    _flown(tmp_path, "burst_2s", check)


def test_pilot_mode_switch_mid_descent_is_never_fought(tmp_path):
    def check(r):
        _triggered(r)
        assert r.outcome.startswith("held: mode changed to AUTO.LOITER: pilot has control"), r.outcome
        assert (r.proxy.get("mode_changed_to") and not r.proxy.get("setpoints_after")
                and not r.proxy.get("mode_requests_after")), r.proxy
        assert r.record_complete, r.replay

    _flown(tmp_path, "pilot_mode_switch", check)


def test_sigkill_mid_descent_then_restart_comes_back_idle_and_hands_guided_nogps_to_loiter(tmp_path):
    def check(r):
        _triggered(r)
        assert r.safe and "restarted idle" in r.outcome, r.outcome
        assert not r.proxy.get("setpoints_after"), r.proxy  # the new process never streamed
        # the vehicle was either already down or handed to LOITER (within GUID_TIMEOUT, now 1 s, the
        # autopilot flies the last setpoint; then climb rate 0)
        assert r.touchdown is not None or "asking LOITER" in r.outcome, r.outcome
        assert r.replay.startswith("cut short") and "replay exit 0" in r.replay, r.replay
        # why the 3 s default GUID_TIMEOUT did not drop the vehicle: the first process lowered it
        killed = (Path(r.workdir) / "companion-killed.log").read_text()
        assert "GUID_TIMEOUT = 3.00 s > 1.00 s (ardupilot.max_guid_timeout_s): lowering it" in killed

    _flown(tmp_path, "companion_sigkill", check, "ardupilot")


def test_abort_flood_from_a_foreign_system_is_refused_and_the_landing_goes_on(tmp_path):
    def check(r):
        _triggered(r)
        assert r.outcome.startswith("landed"), r.outcome
        assert r.proxy.get("injected") == 200 and r.proxy.get("acks_from_daemon") == {2: 200}, r.proxy

    _flown(tmp_path, "foreign_abort_flood", check)


def test_wall_clock_stepped_an_hour_each_way_mid_descent_changes_nothing(tmp_path):
    """scripts/fake_clock in the daemon process: time.time() +1 h at DESCENT, 1 h behind 3 s later;
    only the monotonic clock drives it, so it lands as it would have."""
    def check(r):
        _triggered(r)
        assert r.outcome.startswith("landed") and "stepped +3600 then -7200 s" in r.outcome, r.outcome
        assert "before the landing ended" not in r.outcome, r.outcome  # both steps came mid-landing
        log = (Path(r.workdir) / "companion.log").read_text()
        assert "wall clock now -3600 s" in log  # the step reached the daemon's own clock
        assert r.record_complete, r.replay

    _flown(tmp_path, "clock_step", check)


def test_with_signing_bad_commands_are_refused_counted_by_kind_and_the_signed_land_lands(tmp_path):
    """Signing on (daemon and GCS share a key): unsigned and wrongly signed lands before the signed one
    start nothing; unsigned, wrongly signed, recorded and replayed commands at DESCENT change nothing;
    the daemon's status line counts every one of them under its kind."""
    def check(r):
        _triggered(r)
        assert r.outcome.startswith("landed"), r.outcome  # a refused command may never end the landing
        n = faults.SIGNING_PRE_N + faults.SIGNING_BAD_N
        assert (f"unsigned {n}/{n}, bad_signature {n}/{n}, replayed {faults.SIGNING_RECORDED_N + faults.SIGNING_REPLAYS}/"
                in r.outcome and "NOT all counted" not in r.outcome), r.outcome
        assert r.proxy.get("replayed") == faults.SIGNING_REPLAYS, r.proxy  # the GCS's own signed land, sent again
        assert r.record_complete, r.replay

    _flown(tmp_path, "signing", check)


def test_1e5_fuzzed_datagrams_into_each_port_the_daemon_listens_on_during_a_landing(tmp_path):
    """The issue's size: 10^5 random / mutated datagrams into the autopilot link's port and 10^5 into a
    direct GCS link's port (the daemon listens on nothing else: the camera is a connection it makes),
    all of them while the landing lasts; it lands.  At the unit's SCHED_FIFO (as faults.py and the
    systemd unit run it): 16 000 datagrams/s of junk take most of a core from the daemon, and at nice -5
    on a machine loaded by other work it falls behind and hands back on "attitude stale" (safe, but
    not what this case is about)."""
    def check(r):
        assert r.outcome.startswith("landed"), r.outcome
        assert "100000 into the autopilot port" in r.outcome and "100000 into the gcs port" in r.outcome, r.outcome
        assert r.record_complete, r.replay

    _flown(tmp_path, "fuzz_all_ports", check, priority="fifo")


def test_a_decoy_pad_beside_the_real_one_is_never_landed_on(tmp_path):
    """sitl draws a second pad (tag ids 10-12, not in the companion's layout) 2.5 m beside the real one,
    in view from the start: the landing ends on the real pad (sitl's touchdown judges it)."""
    def check(r):
        assert r.outcome.startswith("landed"), r.outcome
        assert r.touchdown["on_pad"] and r.touchdown["error_m"] < 0.5, r.touchdown  # the real pad, not 2.5 m off
        assert r.record_complete, r.replay

    _flown(tmp_path, "second_pad", check)


def test_an_impostor_with_our_tag_ids_at_impossible_sizes_is_rejected_counted_and_never_landed_on(tmp_path):
    """sitl draws an impostor (the layout's ids 0-2, ids 0 and 2 at 3x the wrong size) 2.5 m beside the
    real pad, in view from the start: the landing ends on the real pad, and the daemon's status line
    counts the rejected sightings (cam=D/F(rej N), N > 0)."""
    def check(r):
        assert r.outcome.startswith("landed"), r.outcome
        assert r.touchdown["on_pad"] and r.touchdown["error_m"] < 0.5, r.touchdown
        n = int(r.outcome.split("the daemon rejected ", 1)[1].split()[0])
        assert n > 0, r.outcome
        assert r.record_complete, r.replay

    _flown(tmp_path, "impostor_tags", check)
