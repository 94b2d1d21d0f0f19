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
from test_companion_daemon import FakeCore, fake_camera_factory, make_cfg, ready, wait_for
from test_ops_signing_daemon import KEY, RawKeepingAutopilot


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


def test_the_daemon_refuses_a_signed_command_replayed_after_its_restart(tmp_path) -> None:
    state = tmp_path / "state" / "signing-state.json"
    cfg = make_cfg()
    cfg = dataclasses.replace(cfg, camera=dataclasses.replace(cfg.camera, source="fake"), signing_state=str(state),
                              signing_key=str(tmp_path / "key"))  # only its presence matters here: the key is passed in
    gcs = MavCodec(255, 190, signing_key=KEY)
    recorded: list[bytes] = []

    async def one_daemon(send_recorded: bool) -> tuple[Daemon, RawKeepingAutopilot]:
        d = Daemon(cfg, core_factory=FakeCore, camera_factory=fake_camera_factory, signing_key=KEY)
        stop = asyncio.Event()
        run = asyncio.ensure_future(d.run(stop))
        while not d.endpoints:
            await asyncio.sleep(0.01)
        loop = asyncio.get_running_loop()
        _, fake = await loop.create_datagram_endpoint(
            lambda: RawKeepingAutopilot(d.autopilot_link.transport.local_port), local_addr=("127.0.0.1", 0))
        feed = asyncio.ensure_future(fake.run())
        try:
            await wait_for(lambda: ready(d))
            if send_recorded:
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
                await asyncio.sleep(1.2)  # a 1 Hz save after the command
        finally:
            feed.cancel()
            stop.set()
            await asyncio.wait_for(run, 5)
            fake.tr.close()
        return d, fake

    asyncio.run(one_daemon(send_recorded=False))
    assert state.exists() and stat.S_IMODE(os.stat(state).st_mode) == 0o600
    assert load_signing_state(state)["autopilot"].streams  # the GCS's stream is stored
    asyncio.run(one_daemon(send_recorded=True))
