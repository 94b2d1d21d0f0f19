"""Signing at daemon level: with a key, the daemon signs all it sends and ignores commands not signed with it.

Uses the daemon tests' fake PX4 autopilot (tests/test_companion_daemon.py) on loopback UDP.
"""

from __future__ import annotations

import asyncio
import dataclasses

from companion.adapters.px4 import OFFBOARD
from companion.daemon import MAV_CMD_USER_2, Daemon
from companion.mavlink_codec import MavCodec, mavlink
from test_companion_daemon import FakeAutopilot, FakeCore, fake_camera_factory, make_cfg, ready, wait_for

KEY = bytes(range(100, 132))


class RawKeepingAutopilot(FakeAutopilot):
    def __init__(self, *a, **kw) -> None:
        super().__init__(*a, **kw)
        self.raw: list[bytes] = []

    def datagram_received(self, data: bytes, addr) -> None:
        self.raw.append(data)
        super().datagram_received(data, addr)


async def _signed_daemon(body, cfg=None) -> None:
    """A signing daemon (fake core and camera) on a raw-keeping fake autopilot; ``body(d, fake)`` runs
    against it.  ``cfg``: the daemon's config (default: the test config with the fake camera)."""
    if cfg is None:
        cfg = make_cfg()
        cfg = dataclasses.replace(cfg, camera=dataclasses.replace(cfg.camera, source="fake"))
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
        await body(d, fake)
    finally:
        feed.cancel()
        stop.set()
        await asyncio.wait_for(run, 5)
        fake.tr.close()


def test_daemon_signs_everything_and_ignores_unsigned_or_wrongly_signed_land() -> None:
    async def body(d: Daemon, fake: RawKeepingAutopilot) -> None:
        await wait_for(lambda: ready(d))  # unsigned telemetry is still accepted (autopilots rarely sign it)
        # 1. unsigned land: no ACK, no landing, no mode change
        fake.gcs = MavCodec(255, 190)
        fake.gcs_command(mavlink.MAV_CMD_NAV_LAND, param2=2)
        # 2. signed with another key: the same
        fake.gcs = MavCodec(255, 190, signing_key=bytes(32))
        fake.gcs_command(mavlink.MAV_CMD_NAV_LAND, param2=2)
        await asyncio.sleep(1.0)
        assert fake.acks() == []
        assert not d.landing and fake.mode != OFFBOARD and not fake.setpoints
        assert d.autopilot_link.codec.stats.unsigned_rejected >= 2
        # 3. signed with the key: accepted and flown
        fake.gcs = MavCodec(255, 190, signing_key=KEY)
        answers = lambda: [a for a in fake.acks() if a[0] == mavlink.MAV_CMD_NAV_LAND]  # noqa: E731
        for _ in range(30):  # like a GCS: retry while refused for "timesync not converged" on a slow machine
            fake.gcs_command(mavlink.MAV_CMD_NAV_LAND, param2=2)
            await asyncio.sleep(0.3)
            if any(a[1] == mavlink.MAV_RESULT_IN_PROGRESS for a in answers()):
                break
        assert answers(), "a correctly signed command got no answer"
        # long-running land command: IN_PROGRESS while it flies
        await wait_for(lambda: any(a[1] == mavlink.MAV_RESULT_IN_PROGRESS for a in fake.acks()))
        await wait_for(lambda: fake.mode == OFFBOARD)
        assert d.landing
        # an unsigned abort mid-landing is ignored too: the landing goes on
        fake.gcs = MavCodec(255, 190)
        fake.gcs_command(MAV_CMD_USER_2)
        await asyncio.sleep(0.5)
        assert d.landing and all(a[0] != MAV_CMD_USER_2 for a in fake.acks())
        # every frame the daemon sent verifies with the key (a keyed codec that refuses unsigned)
        check = MavCodec(1, 1, signing_key=KEY)
        frames = sum(len(check.decode_datagram(raw)) for raw in fake.raw)
        assert frames > 50 and check.stats.unsigned_rejected == 0 and check.stats.bad_data == 0

    asyncio.run(asyncio.wait_for(_signed_daemon(body), 30))


def test_a_replayed_signed_command_is_refused_and_counted() -> None:
    """A recording of a correctly signed land command, sent again after the landing was aborted,
    must not start a landing: its signature timestamp is not newer than the stream's last."""
    from companion.daemon import MAV_CMD_USER_1

    async def body(d: Daemon, fake: RawKeepingAutopilot) -> None:
        await wait_for(lambda: ready(d))
        gcs = MavCodec(255, 190, signing_key=KEY)
        land = gcs.encode(mavlink.MAVLink_command_long_message(1, 191, MAV_CMD_USER_1, 0, 0, 0, 0, 0, 0, 0, 0))
        for _ in range(30):  # retried as a GCS does while "timesync not converged"; each try freshly signed
            fake.tr.sendto(land, fake.dst)
            await asyncio.sleep(0.3)
            if d.landing:
                break
            land = gcs.encode(mavlink.MAVLink_command_long_message(1, 191, MAV_CMD_USER_1, 0, 0, 0, 0, 0, 0, 0, 0))
        assert d.landing
        fake.tr.sendto(gcs.encode(mavlink.MAVLink_command_long_message(1, 191, MAV_CMD_USER_2, 0, 0, 0, 0, 0, 0, 0, 0)),
                       fake.dst)
        await wait_for(lambda: not d.landing, 5.0)
        n_cmd = d.counters.commands
        bad0 = d.autopilot_link.codec.stats.bad_signature
        for _ in range(3):
            fake.tr.sendto(land, fake.dst)  # the recording, replayed
        await asyncio.sleep(0.5)
        assert not d.landing and d.counters.commands == n_cmd
        # counted (pymavlink reports a failed check both as a bad signature and via the unsigned
        # callback, so each refused frame moves the counter by 2 here)
        assert d.autopilot_link.codec.stats.bad_signature - bad0 >= 3

    asyncio.run(asyncio.wait_for(_signed_daemon(body), 30))


def test_refused_commands_are_counted_once_each_by_kind_and_shown_on_the_status_line() -> None:
    """Mid-landing: unsigned, wrongly signed and replayed signed commands do nothing, and the daemon
    counts each frame once under its kind (unsigned / bad_signature / replayed); a correctly signed
    command after them is still obeyed."""
    from companion.daemon import MAV_CMD_USER_1

    def cmd(codec: MavCodec, command: int) -> bytes:
        return codec.encode(mavlink.MAVLink_command_long_message(1, 191, command, 0, 0, 0, 0, 0, 0, 0, 0))

    async def body(d: Daemon, fake: RawKeepingAutopilot) -> None:
        await wait_for(lambda: ready(d))
        # an abort signed with the key, recorded before this GCS session began (its timestamp is older)
        recorded_abort = cmd(MavCodec(255, 190, signing_key=KEY), MAV_CMD_USER_2)
        await asyncio.sleep(0.05)
        gcs = MavCodec(255, 190, signing_key=KEY)
        land = cmd(gcs, MAV_CMD_USER_1)
        for _ in range(30):
            fake.tr.sendto(land, fake.dst)
            await asyncio.sleep(0.3)
            if d.landing:
                break
            land = cmd(gcs, MAV_CMD_USER_1)
        assert d.landing
        fake.tr.sendto(cmd(gcs, MAV_CMD_USER_1), fake.dst)  # moves the stream on past ``land``
        await asyncio.sleep(0.2)
        n_cmd = d.counters.commands
        for _ in range(2):
            fake.tr.sendto(cmd(MavCodec(255, 190), MAV_CMD_USER_2), fake.dst)  # unsigned abort
        for _ in range(3):
            fake.tr.sendto(cmd(MavCodec(255, 190, signing_key=bytes(32)), MAV_CMD_USER_2), fake.dst)  # another key
        fake.tr.sendto(recorded_abort, fake.dst)
        for _ in range(3):
            fake.tr.sendto(land, fake.dst)  # the first land command, replayed
        # a refused frame in front of a good one in one datagram (the codec's resync path)
        fake.tr.sendto(cmd(MavCodec(255, 190, signing_key=bytes(32)), MAV_CMD_USER_2)
                       + d.autopilot_link.codec.encode(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3)), fake.dst)
        await asyncio.sleep(0.5)
        assert d.landing and d.counters.commands == n_cmd
        assert d.signing_refused() == {"unsigned": 2, "bad_signature": 4, "replayed": 4}
        assert "refused=unsigned:2,bad_signature:4,replayed:4" in d.status_line(d.clock())
        fake.tr.sendto(cmd(gcs, MAV_CMD_USER_2), fake.dst)  # correctly signed abort: obeyed
        await wait_for(lambda: not d.landing, 5.0)

    asyncio.run(asyncio.wait_for(_signed_daemon(body), 30))
