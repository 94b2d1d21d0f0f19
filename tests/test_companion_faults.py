"""The daemon's answers to the fault matrix's cases that need no whole landing (issue 13).

In-process against the fake PX4 of tests/test_companion_daemon.py (loopback UDP, fake landing
core): a command from a system that is not a GCS, command floods, an autopilot failsafe's mode
change, a daemon restarted while the vehicle is still in its offboard mode, the system clock
stepped by an hour.  The real-time end-to-end versions are rows of ``scripts/faults.py``.
"""

from __future__ import annotations

import asyncio
import time

import pytest

from companion.adapters.px4 import AUTO_LOITER, OFFBOARD, px4_custom_mode
from companion.config import IdentityConfig
from companion.daemon import MAV_CMD_USER_1, MAV_CMD_USER_2, Daemon
from companion.mavlink_codec import MavCodec, mavlink
from companion.session import FOREIGN_WARN_S
from estimation.measurements import Phase
from test_companion_daemon import FakeAutopilot, _scenario, make_cfg, ready, run, wait_for

AUTO_RTL = px4_custom_mode(4, 5)


async def _landing(d: Daemon, fake: FakeAutopilot) -> None:
    await wait_for(lambda: ready(d))
    fake.gcs_command(MAV_CMD_USER_1)
    await wait_for(lambda: fake.mode == OFFBOARD and d.adapter.state.value == "ENGAGED")


def _command_from(fake: FakeAutopilot, codec: MavCodec, command: int, param2: float = 0.0) -> None:
    fake._send(codec, mavlink.MAVLink_command_long_message(1, 191, command, 0, 0, param2, 0, 0, 0, 0, 0))


def _acks_to(fake: FakeAutopilot, sysid: int) -> list[tuple[int, int]]:
    return [(m.command, m.result) for m in fake.to_gcs if m.get_type() == "COMMAND_ACK" and m.target_system == sysid]


def _rate(fake: FakeAutopilot, t0: float, t1: float) -> float:
    return sum(t0 <= t < t1 for t, _ in fake.setpoints) / (t1 - t0)


def test_abort_flood_from_a_system_that_is_not_a_gcs_is_refused_counted_and_announced_once() -> None:
    async def body(d: Daemon, fake: FakeAutopilot) -> None:
        await _landing(d, fake)
        stranger = MavCodec(77, 190)
        t0 = time.monotonic()
        for k in range(200):  # 200 aborts at ~200 Hz
            _command_from(fake, stranger, MAV_CMD_USER_2)
            await asyncio.sleep(0.005)
        t1 = time.monotonic()
        await asyncio.sleep(0.3)
        assert d.landing and d.core.phase == Phase.TRACKING  # not aborted
        assert d.counters.foreign_commands == 200
        acks = _acks_to(fake, 77)
        assert len(acks) == 200 and set(acks) == {(MAV_CMD_USER_2, mavlink.MAV_RESULT_DENIED)}
        said = [t for t in fake.texts() if "not a GCS" in t]
        assert len(said) == 1 and "system 77" in said[0]  # one warning per FOREIGN_WARN_S, not 200
        assert t1 - t0 < FOREIGN_WARN_S
        assert _rate(fake, t0, t1) >= 35  # the 50 Hz control loop kept its period (slack for a loaded machine)
        # the configured GCS is still obeyed
        fake.gcs_command(MAV_CMD_USER_2)
        await wait_for(lambda: (MAV_CMD_USER_2, mavlink.MAV_RESULT_ACCEPTED) in _acks_to(fake, 255))
        assert d.core.phase == Phase.ABORT

    run(_scenario(make_cfg(), body))


def test_gcs_system_ids_are_configurable_and_validated() -> None:
    async def body(d: Daemon, fake: FakeAutopilot) -> None:
        await wait_for(lambda: ready(d))
        _command_from(fake, MavCodec(42, 190), MAV_CMD_USER_1)  # a configured GCS: a landing starts
        await wait_for(lambda: d.landing)
        assert d.counters.foreign_commands == 0
        fake.gcs_command(MAV_CMD_USER_2)  # 255 is not configured here: refused
        await wait_for(lambda: d.counters.foreign_commands == 1)
        assert d.landing

    run(_scenario(make_cfg(identity=IdentityConfig(gcs_system_ids=(42,))), body))
    from config.loader import ConfigError

    with pytest.raises(ConfigError, match="gcs_system_ids"):
        IdentityConfig(gcs_system_ids=(0,))
    with pytest.raises(ConfigError, match="gcs_system_ids"):
        IdentityConfig(gcs_system_ids=())


def test_land_command_flood_from_the_gcs_does_not_starve_the_control_loop() -> None:
    async def body(d: Daemon, fake: FakeAutopilot) -> None:
        await _landing(d, fake)
        t0 = time.monotonic()
        for k in range(1000):  # ~500 Hz for 2 s
            fake.gcs_command(mavlink.MAV_CMD_NAV_LAND, param2=2)
            if k % 5 == 4:
                await asyncio.sleep(0.01)
        t1 = time.monotonic()
        await asyncio.sleep(0.3)
        assert d.landing and d.core.phase == Phase.TRACKING
        assert _rate(fake, t0, t1) >= 35
        in_progress = [a for a in fake.acks() if a[0] == mavlink.MAV_CMD_NAV_LAND and a[1] == mavlink.MAV_RESULT_IN_PROGRESS]
        assert len(in_progress) >= 1000  # each one answered "already landing"
        assert len(fake.mode_cmds) == 1  # one OFFBOARD request, no re-engage per command

    run(_scenario(make_cfg(), body))


def test_autopilot_failsafe_mode_change_stops_commanding_and_names_the_autopilot() -> None:
    async def body(d: Daemon, fake: FakeAutopilot) -> None:
        await _landing(d, fake)
        await asyncio.sleep(0.3)
        n_cmds = len(fake.mode_cmds)
        fake.mode = AUTO_RTL  # RC loss: the failsafe switched to RTL
        fake.heartbeat()
        t_hb = time.monotonic()
        await asyncio.sleep(1.0)
        after = [t for t, _ in fake.setpoints if t > t_hb + 0.025]
        assert after == []
        assert len(fake.mode_cmds) == n_cmds  # never asks for its mode back, nor for hold
        assert not d.landing
        assert any("AUTO.RTL" in t and "autopilot has control" in t for t in fake.texts())
        assert fake.acks()[-1] == (MAV_CMD_USER_1, mavlink.MAV_RESULT_FAILED, 0)

    run(_scenario(make_cfg(), body))


def test_restarted_daemon_hands_an_orphaned_offboard_to_hold_and_never_streams() -> None:
    """The daemon starts while the autopilot is armed in OFFBOARD (its predecessor was SIGKILLed
    mid-landing): it asks for the hold mode, says why, and sends no setpoint."""
    async def body(d: Daemon, fake: FakeAutopilot) -> None:
        fake.mode = OFFBOARD
        await wait_for(lambda: fake.mode == AUTO_LOITER, 5.0)
        await asyncio.sleep(1.5)
        assert fake.setpoints == []
        assert not d.landing and d.adapter.state.value == "IDLE"
        assert any("without a landing of ours" in t and "AUTO.LOITER" in t for t in fake.texts())
        assert len(fake.mode_cmds) == 1  # answered: no follow-up once the heartbeat shows the hold

    run(_scenario(make_cfg(), body))


def test_offboard_chosen_by_someone_else_long_after_start_is_left_alone() -> None:
    async def body(d: Daemon, fake: FakeAutopilot) -> None:
        await wait_for(lambda: ready(d))
        await asyncio.sleep(5.5)  # beyond ORPHAN_WINDOW_S after our first heartbeat
        fake.mode = OFFBOARD  # another offboard program (MAVSDK ...) took the vehicle
        await asyncio.sleep(1.5)
        assert fake.mode_cmds == [] and fake.setpoints == []

    run(_scenario(make_cfg(), body))


def test_system_clock_stepped_by_an_hour_mid_landing_changes_nothing(monkeypatch) -> None:
    """Only the monotonic clock drives the daemon: time.time() jumping +1 h then -1 h mid-landing
    changes neither the setpoint stream nor the stamps mapped through TIMESYNC."""
    real_time = time.time

    async def body(d: Daemon, fake: FakeAutopilot) -> None:
        await _landing(d, fake)
        t0 = time.monotonic()
        monkeypatch.setattr(time, "time", lambda: real_time() + 3600.0)
        await asyncio.sleep(1.0)
        t1 = time.monotonic()
        monkeypatch.setattr(time, "time", lambda: real_time() - 3600.0)
        await asyncio.sleep(1.0)
        t2 = time.monotonic()
        assert d.landing and d.core.phase == Phase.TRACKING
        assert _rate(fake, t0, t1) >= 35 and _rate(fake, t1, t2) >= 35
        sp = fake.setpoints[-1][1]
        assert abs(sp.time_boot_ms - fake.now_ms()) < 100  # still on the autopilot's clock
        assert d.timesync.converged

    run(_scenario(make_cfg(), body))


def test_autopilot_reboot_mid_landing_drops_the_clock_map_hands_back_and_resyncs() -> None:
    """time_boot_ms restarts (the fake's boot instant moves to now): the landing ends with the reason,
    no sample stamped through the old TIMESYNC mapping reaches the core, and TIMESYNC converges
    again on the new boot clock before samples are used."""
    async def body(d: Daemon, fake: FakeAutopilot) -> None:
        await _landing(d, fake)
        await asyncio.sleep(0.3)
        core = d.core
        fed_before = dict(core.samples)
        fake.t0 = time.monotonic()  # rebooted: its clock starts again at 0
        t_boot = time.monotonic()
        await wait_for(lambda: not d.landing, 2.0)
        assert d.counters.reboots == 1 and not d.timesync.converged
        assert "rebooted" in core.abort_reason
        # the old core got nothing after the reboot (at most what was mapped before it was seen)
        assert core.samples.get("attitude", 0) - fed_before.get("attitude", 0) <= 3
        assert not [t for t, _ in fake.setpoints if t > t_boot + 0.05]
        await wait_for(lambda: d.timesync.converged, 10.0)
        assert abs(d.timesync.to_remote(time.monotonic()) - (time.monotonic() - fake.t0)) < 0.05
        assert fake.acks()[-1] == (MAV_CMD_USER_1, mavlink.MAV_RESULT_FAILED, 0)

    run(_scenario(make_cfg(), body))
