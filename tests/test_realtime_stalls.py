"""Telling a stalled machine from a failed case (scripts/faults.py ``stall_ms``, ``checked_in_real_time``).

A real-time landing whose processes were not scheduled for a second ends in the autopilot's
failsafe whatever its fault was (CI once saw it: the signing case "held: mode changed to
AUTO.LOITER", reproduced by stopping the daemon for 1.3 s).  These tests hold the evidence (sitl's
most-behind figure, the daemon's longest setpoint gap in its record) and the rule built on it: fly
again only when the evidence is there, and never let a second flight hide a failure of the first
that ran in real time."""

from __future__ import annotations

import asyncio
import dataclasses
import io
import sys
import time
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
import faults  # noqa: E402

from companion.flight_record import FlightRecorder  # noqa: E402
from companion.mavlink_codec import MavCodec, mavlink  # noqa: E402


def _result(outcome: str, stall_ms: float, case: str = "signing", triggered: bool = True) -> faults.Result:
    end = outcome.split("held: ", 1)[1].split(";")[0] if outcome.startswith("held: ") else outcome.split(" (")[0]
    return faults.Result(case, "px4", "landed", outcome, outcome.startswith("landed"), True, end_reason=end,
                         triggered=triggered, stall_ms=stall_ms, stall=f"daemon setpoints {stall_ms:.0f} ms")


def _fly(results: list[faults.Result]):
    flown: list[Path] = []

    def fly(workdir: Path) -> faults.Result:
        flown.append(workdir)
        return results[len(flown) - 1]

    return fly, flown


def _landed(r: faults.Result) -> None:
    assert r.outcome.startswith("landed"), r.outcome


def test_a_case_that_passes_is_flown_once(tmp_path):
    fly, flown = _fly([_result("landed (0.02 m)", 30.0)])
    r, note = faults.checked_in_real_time(fly, tmp_path, _landed)
    assert r.outcome.startswith("landed") and note == "" and flown == [tmp_path]


def test_a_failure_flown_in_real_time_fails_at_once_and_is_never_flown_again(tmp_path):
    fly, flown = _fly([_result("held: mode changed to AUTO.LOITER: pilot has control", 40.0),
                       _result("landed (0.02 m)", 30.0)])
    with pytest.raises(AssertionError, match="flown in real time: longest stalls daemon setpoints 40 ms"):
        faults.checked_in_real_time(fly, tmp_path, _landed)
    assert flown == [tmp_path]


def test_a_failure_of_a_stalled_flight_is_flown_again_and_the_note_says_why(tmp_path):
    fly, flown = _fly([_result("held: mode changed to AUTO.LOITER: pilot has control", 1329.0),
                       _result("landed (0.02 m)", 30.0)])
    r, note = faults.checked_in_real_time(fly, tmp_path, _landed)
    assert flown == [tmp_path, tmp_path / "again"]
    assert r.outcome.startswith("landed")
    assert "stalled (daemon setpoints 1329 ms)" in note and "AUTO.LOITER" in note


def test_a_second_failure_fails_and_names_both_flights(tmp_path):
    fly, _ = _fly([_result("held: attitude stale (0.41 s)", 410.0),
                   _result("held: mode changed to AUTO.LOITER: pilot has control", 20.0)])
    with pytest.raises(AssertionError) as err:
        faults.checked_in_real_time(fly, tmp_path, _landed)
    text = str(err.value)
    assert "AUTO.LOITER" in text and "attitude stale" in text and "410 ms" in text and "20 ms" in text


def test_a_stalled_flight_whose_failure_a_stall_cannot_cause_is_never_flown_again(tmp_path):
    """A wrong count, or a pilot hand-over case ending in the hand-over it is about: not the machine's."""
    def counted(r):
        assert "NOT all counted" not in r.outcome, r.outcome

    fly, flown = _fly([_result("landed (0.02 m); refused: unsigned 14/15 -- NOT all counted", 900.0),
                       _result("landed (0.02 m)", 30.0)])
    with pytest.raises(AssertionError, match="a stall does not end a landing that way"):
        faults.checked_in_real_time(fly, tmp_path, counted)
    assert flown == [tmp_path]
    # the pilot's switch is the case: its "mode changed" is no failsafe of a stalled companion
    r = _result("held: mode changed to AUTO.LOITER: pilot has control", 900.0, case="pilot_mode_switch")
    assert not faults.stall_can_explain(r)
    assert faults.stall_can_explain(_result("held: mode changed to AUTO.LOITER: pilot has control", 900.0))
    assert faults.stall_can_explain(_result("held: attitude stale (0.41 s): autopilot hold", 900.0))
    assert faults.stall_can_explain(_result("landed (0.02 m)", 900.0, triggered=False))  # ended before its fault


def test_the_stall_limit_is_below_the_shipped_attitude_stale_limit():
    """A stall that can end a landing on "attitude stale" must count as one, or such a flight would fail
    the test though the machine decided it."""
    from companion.config import load_companion_config

    root = Path(__file__).resolve().parents[1]
    for name in ("sitl-px4.yaml", "sitl-ardupilot.yaml"):
        cfg = load_companion_config(root / "config" / name)
        assert faults.STALL_MS < cfg.stale.attitude_s * 1e3, name


def _setpoint(codec: MavCodec) -> bytes:
    msg = mavlink.MAVLink_set_attitude_target_message(0, 1, 1, 0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, 0.5)
    return codec.encode(msg)


def test_the_daemons_longest_setpoint_gap_is_read_from_its_record(tmp_path):
    rec = FlightRecorder(tmp_path / "landing-000001", t_s=100.0, auto_flush=False)
    codec = MavCodec(1, 191)
    hb = codec.encode(mavlink.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3))
    t = 100.0
    for k in range(40):
        t += 1.2 if k == 20 else 0.02  # one 1.2 s hole in the stream
        rec.mavlink_out(t, _setpoint(codec))
        rec.mavlink_out(t + 0.005, hb)  # other messages in between do not count
    rec.close()
    gap = faults._setpoint_gap_ms(tmp_path / "landing-000001")
    assert gap == pytest.approx(1200.0, abs=1.0)
    assert faults._setpoint_gap_ms(None) == 0.0


def test_a_stall_the_landing_ended_in_and_a_hole_in_the_attitude_stream_count_too(tmp_path):
    """The CI failure's shape: stalled, woke, read the failsafe's heartbeat and ended, no setpoint after."""
    rec = FlightRecorder(tmp_path / "landing-000001", t_s=100.0, auto_flush=False)
    codec, ap = MavCodec(1, 191), MavCodec(1, 1)
    att = ap.encode(mavlink.MAVLink_attitude_message(0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    t = 100.0
    for _ in range(20):
        t += 0.02
        rec.mavlink_out(t, _setpoint(codec))
        rec.mavlink_in(t + 0.001, att)
    rec.event(t + 1.3, "landing_end", reason="mode changed to AUTO.LOITER: pilot has control")
    rec.close()
    assert faults._setpoint_gap_ms(tmp_path / "landing-000001") == pytest.approx(1300.0, abs=2.0)
    rec2 = FlightRecorder(tmp_path / "landing-000002", t_s=100.0, auto_flush=False)
    t = 100.0
    for k in range(40):
        t += 0.02
        rec2.mavlink_out(t, _setpoint(codec))
        if not 10 <= k < 30:  # 0.42 s without attitude while the daemon kept sending
            rec2.mavlink_in(t + 0.001, att)
    rec2.close()
    assert faults._setpoint_gap_ms(tmp_path / "landing-000002") == pytest.approx(420.0, abs=2.0)


def test_sitls_figure_counts_only_if_it_grew_during_the_landing():
    from types import SimpleNamespace

    sitl = SimpleNamespace(stderr=["t= 1s max_behind=0.80s", "t= 2s max_behind=0.80s", "t= 3s max_behind=0.80s",
                                   "t= 4s max_behind=1.30s"])
    assert faults._sitl_behind_ms(sitl, 1, 3) == 0.0  # the start-up's 0.8 s, not the landing's
    assert faults._sitl_behind_ms(sitl, 1, 4) == pytest.approx(1300.0)
    assert faults._sitl_behind_ms(sitl) == pytest.approx(1300.0)


def test_sitl_says_how_far_behind_the_wall_clock_it_once_was(tmp_path):
    """A step hook that blocks sitl's loop for 0.4 s once (as a machine that does not schedule it):
    its status line says max_behind=0.4 s after, and faults reads it back."""
    from sitl.autopilot import Autopilot
    from sitl.autopilot.params import default_params
    from sitl.realtime import LinkConfig, RealtimeSim
    from sitl.scenario import load_scenario
    from sitl.world import World

    world = World(load_scenario("thesis"), 1)
    ap = Autopilot(world, "px4", default_params("px4"))
    status = io.StringIO()
    sim = RealtimeSim(ap, [LinkConfig("api", 0, "127.0.0.1", 9)], duration_s=1.0, status_interval_s=0.0,
                      status_out=status, events_out=io.StringIO())
    blocked = []

    def hook(s, readings):  # noqa: ANN001, ARG001
        if not blocked and s.world.t_s > 0.2:
            blocked.append(True)
            time.sleep(0.4)

    sim.step_hooks.append(hook)
    assert "max_behind" not in sim.status_line()
    asyncio.run(sim.run())
    line = sim.status_line()
    assert "max_behind=" in line, line
    proc = dataclasses.make_dataclass("P", [("stderr", list)])([line])
    assert faults._sitl_behind_ms(proc) == pytest.approx(400.0, abs=60.0)


def _hold_the_interpreter(s: float) -> None:
    """Keep this thread on the interpreter for ``s`` (the proxy's thread cannot run: a stalled process)."""
    old = sys.getswitchinterval()
    sys.setswitchinterval(5.0)
    try:
        t_end = time.monotonic() + s
        while time.monotonic() < t_end:
            pass
    finally:
        sys.setswitchinterval(old)


def test_the_proxy_counts_its_stalls_only_while_the_landing_flies():
    """Start-up (processes spawning and importing) gave 0.5-1.7 s loop passes in every case of a fault
    matrix that landed fine: only arm() (the land command accepted) to landing_over() counts."""
    import socket

    from fault_proxy import LinkFault, UdpFaultProxy

    from companion import procs

    socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(2)]
    for s in socks:
        s.bind(("127.0.0.1", 0))
    px = UdpFaultProxy(procs.free_port(), socks[0].getsockname()[1], socks[1].getsockname()[1], LinkFault(),
                       np.random.default_rng(0)).start()
    try:
        time.sleep(0.2)
        _hold_the_interpreter(0.4)  # before the landing
        time.sleep(0.2)
        assert px.stats.max_loop_gap_ms < 200.0, px.stats.max_loop_gap_ms
        px.arm()
        time.sleep(0.2)
        _hold_the_interpreter(0.4)  # during it
        time.sleep(0.2)
        during = px.stats.max_loop_gap_ms
        assert during > 300.0, during
        px.landing_over()
        time.sleep(0.1)
        _hold_the_interpreter(0.8)  # teardown
        time.sleep(0.2)
        assert px.stats.max_loop_gap_ms == during
    finally:
        px.stop()
        for s in socks:
            s.close()


def test_an_e2e_failure_report_says_how_long_sitl_and_the_daemon_were_not_scheduled():
    from types import SimpleNamespace

    from e2e_util import stalls

    sitl = SimpleNamespace(stderr=["t=  3.0s px4 mode=OFFBOARD lag=0.20s max_behind=0.42s [api@127.0.0.1:1]"])
    comp = SimpleNamespace(stderr=["msg=status ap=px4 mode=OFFBOARD late=3/1329ms skip=1 refused="])
    assert stalls(sitl, comp) == ("stalls: sitl at most 0.42 s behind the wall clock, the daemon's worst control "
                                  "tick 1329 ms late")
