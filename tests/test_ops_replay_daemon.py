"""A record written by the real daemon (real Lander, fake autopilot on loopback) replays exactly.

This is the check that the daemon feeds the core only through the recorder:
anything reaching the core around it would make the replayed setpoints differ.
"""

from __future__ import annotations

import asyncio
import dataclasses

from companion.daemon import MAV_CMD_USER_1, MAV_CMD_USER_2, Daemon
from companion.mavlink_codec import mavlink
from companion.replay import format_report, replay
from test_companion_daemon import FakeAutopilot, fake_camera_factory, make_cfg, wait_for


def test_daemon_record_of_a_landing_and_abort_replays_exactly(tmp_path) -> None:
    cfg = make_cfg(record_dir=str(tmp_path))
    cfg = dataclasses.replace(cfg, camera=dataclasses.replace(cfg.camera, source="fake"))

    async def scenario() -> Daemon:
        d = Daemon(cfg, camera_factory=fake_camera_factory)  # the real guidance.lander.Lander
        stop = asyncio.Event()
        run = asyncio.ensure_future(d.run(stop))
        while not d.endpoints:
            await asyncio.sleep(0.01)
        loop = asyncio.get_running_loop()
        _, fake = await loop.create_datagram_endpoint(
            lambda: FakeAutopilot(d.autopilot_link.transport.local_port), local_addr=("127.0.0.1", 0))
        feed = asyncio.ensure_future(fake.run())
        try:
            await wait_for(lambda: d.recorder is not None and d.camera is not None and d.camera.stats.frames > 3, 10)
            # the land command is long-running: IN_PROGRESS while it flies (ACCEPTED only at touchdown)
            started = (mavlink.MAV_RESULT_IN_PROGRESS, mavlink.MAV_RESULT_ACCEPTED)
            accepted = lambda: any(a[0] == MAV_CMD_USER_1 and a[1] in started for a in fake.acks())  # noqa: E731
            for _ in range(40):  # a GCS retries while the daemon says "timesync not converged"
                fake.gcs_command(MAV_CMD_USER_1)
                await asyncio.sleep(0.3)
                if accepted():
                    break
            assert accepted(), fake.texts()
            await asyncio.sleep(1.5)
            fake.gcs_command(MAV_CMD_USER_2)
            await asyncio.sleep(0.5)
        finally:
            feed.cancel()
            stop.set()
            await asyncio.wait_for(run, 5)
            fake.tr.close()
        return d

    asyncio.run(asyncio.wait_for(scenario(), 40))
    records = sorted(p for p in tmp_path.iterdir() if p.name.startswith("landing-"))
    assert records, "no flight record written"
    rep = replay(records[0])
    assert rep.steps > 50 and rep.inputs > 100, format_report(rep, 1e-9)
    assert rep.reproduced(tol=1e-9), format_report(rep, 1e-9)
    assert rep.wire_compared > 50  # the SET_ATTITUDE_TARGETs in the tlog match the replayed setpoints
