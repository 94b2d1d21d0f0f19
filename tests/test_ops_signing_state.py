"""Signing timestamps kept across restarts (companion.signing_state, issue 13's security cases).

Without the store, a daemon restarted by systemd forgot each stream's last timestamp, and a signed
command recorded before the restart was obeyed when sent again within a minute of it (the spec's
new-stream rule).  With it, the replay is refused and counted as replayed; our own timestamp
never goes back behind what we sent, even when the wall clock did.
"""

from __future__ import annotations

import asyncio
import dataclasses
import logging
import os
import stat
import time

from companion.adapters.px4 import OFFBOARD
from companion.daemon import Daemon
from companion.mavlink_codec import MavCodec, mavlink
from companion.signing_state import SigningState, load_signing_state, save_signing_state
from test_companion_daemon import make_cfg, ready, wait_for
from test_ops_signing_daemon import KEY, _signed_daemon


def _land(gcs: MavCodec) -> bytes:
    return gcs.encode(mavlink.MAVLink_command_long_message(1, 191, mavlink.MAV_CMD_NAV_LAND, 0, 0, 2, 0, 0, 0, 0, 0))


def test_state_round_trips_atomically_with_mode_0600(tmp_path):
    p = tmp_path / "signing-state.json"
    st = {"autopilot": SigningState(123, {(0, 255, 190): 456, (1, 1, 1): 7}), "gcs": SigningState(9, {})}
    save_signing_state(p, st)
    assert load_signing_state(p) == st
    assert stat.S_IMODE(os.stat(p).st_mode) == 0o600
    assert [f.name for f in tmp_path.iterdir()] == ["signing-state.json"]  # no temporary file left


def test_a_missing_file_is_a_first_start_and_a_malformed_one_is_named_and_ignored(tmp_path, caplog):
    assert load_signing_state(tmp_path / "none.json") == {}
    bad = tmp_path / "bad.json"
    for text in ("{not json", '{"autopilot": {"timestamp": "x"}}', '{"gcs": {"timestamp": 1, "streams": {"1,2": 3}}}'):
        bad.write_text(text)
        caplog.clear()
        with caplog.at_level(logging.WARNING):
            assert load_signing_state(bad) == {}
        assert str(bad) in caplog.text and "malformed" in caplog.text


def test_a_restored_codec_refuses_a_command_recorded_before_the_restart():
    gcs = MavCodec(255, 190, signing_key=KEY)
    before = MavCodec(1, 191, signing_key=KEY)
    recorded = _land(gcs)
    assert [m.get_type() for m in before.decode_datagram(recorded)] == ["COMMAND_LONG"]
    saved = before.signing_snapshot()
    # a daemon restarted without the store obeys the recorded command (a new stream within a minute)
    forgetful = MavCodec(1, 191, signing_key=KEY)
    assert [m.get_type() for m in forgetful.decode_datagram(recorded)] == ["COMMAND_LONG"]
    # restored from the store it refuses it, counted as replayed; a fresh command still passes
    restored = MavCodec(1, 191, signing_key=KEY)
    restored.restore_signing(saved)
    assert restored.decode_datagram(recorded) == []
    assert restored.stats.refused.get("replayed", 0) == 1
    assert [m.get_type() for m in restored.decode_datagram(_land(gcs))] == ["COMMAND_LONG"]


def test_our_timestamp_never_goes_back_when_the_wall_clock_did(monkeypatch):
    first = MavCodec(1, 191, signing_key=KEY)
    for _ in range(5):
        first.encode(mavlink.MAVLink_heartbeat_message(18, 8, 0, 0, 0, 3))
    saved = first.signing_snapshot()
    real = time.time
    monkeypatch.setattr(time, "time", lambda: real() - 3600.0)  # a Pi without RTC, before NTP
    later = MavCodec(1, 191, signing_key=KEY)
    assert later.signing_snapshot().timestamp < saved.timestamp
    later.restore_signing(saved)
    assert later.signing_snapshot().timestamp > saved.timestamp


def _signing_cfg(tmp_path):
    cfg = make_cfg()
    return dataclasses.replace(cfg, camera=dataclasses.replace(cfg.camera, source="fake"),
                               signing_state=str(tmp_path / "state" / "signing-state.json"),
                               signing_key=str(tmp_path / "key"))  # only its presence matters here: the key is passed in


async def _one_daemon(cfg, recorded: list[bytes], gcs: MavCodec | None, on_landing=None) -> None:
    """A daemon on a fake autopilot link.  ``gcs`` given: send it a signed land command (kept in
    ``recorded``) until it lands, then call ``on_landing()``; ``gcs`` None: replay ``recorded`` and
    check the daemon refuses it."""
    async def body(d: Daemon, fake) -> None:
        await wait_for(lambda: ready(d))
        if gcs is None:
            for dg in recorded:  # the attacker's copy of the land command, sent again
                fake.tr.sendto(dg, fake.dst)
            await asyncio.sleep(1.0)
            assert not d.landing and fake.mode != OFFBOARD
            assert d.signing_refused()["replayed"] >= 1
        else:
            for _ in range(30):  # like a GCS: retry while refused for "timesync not converged"
                dg = _land(gcs)
                recorded.append(dg)
                fake.tr.sendto(dg, fake.dst)
                await asyncio.sleep(0.3)
                if d.landing:
                    break
            assert d.landing
            if on_landing is not None:
                on_landing()
    await _signed_daemon(body, cfg)


def test_the_daemon_refuses_a_signed_command_replayed_after_its_restart(tmp_path) -> None:
    cfg = _signing_cfg(tmp_path)
    state = tmp_path / "state" / "signing-state.json"
    recorded: list[bytes] = []
    asyncio.run(_one_daemon(cfg, recorded, MavCodec(255, 190, signing_key=KEY)))
    assert state.exists() and stat.S_IMODE(os.stat(state).st_mode) == 0o600
    assert load_signing_state(state)["autopilot"].streams  # the GCS's stream is stored
    asyncio.run(_one_daemon(cfg, recorded, None))


def test_a_crash_just_after_a_signed_command_does_not_open_a_replay_of_it(tmp_path) -> None:
    """The state on disk within ~0.3 s of the land command (what a SIGKILL or a power-on watchdog
    restart would leave, with no clean shutdown to save it) already holds the command's timestamp,
    and a daemon restarted from it refuses the recorded command.  (The 5 s periodic save alone left
    a few seconds after every command in which a crash reopened the replay.)"""
    cfg = _signing_cfg(tmp_path)
    state = tmp_path / "state" / "signing-state.json"
    crashed = tmp_path / "at-the-crash.json"
    recorded: list[bytes] = []

    def crash_copy() -> None:
        time.sleep(0.3)  # the write runs in a thread; the event loop is not needed for it
        crashed.write_bytes(state.read_bytes())
    asyncio.run(_one_daemon(cfg, recorded, MavCodec(255, 190, signing_key=KEY), on_landing=crash_copy))
    state.write_bytes(crashed.read_bytes())  # the clean shutdown's save never happened
    assert any(k[1] == 255 for k in load_signing_state(state)["autopilot"].streams), "the GCS stream was not stored as it arrived"
    asyncio.run(_one_daemon(cfg, recorded, None))
