"""Flight records from the daemon: on by default (record_dir: auto), rotated by count / size, and a
full disk costs the record, never the landing."""

from __future__ import annotations

import asyncio
import dataclasses
import logging
from pathlib import Path

from companion.daemon import MAV_CMD_USER_1, MAV_CMD_USER_2, Daemon
from companion.flight_record import list_records, read_events

from test_companion_daemon import OFFBOARD, FakeAutopilot, _scenario, make_cfg, ready, run, wait_for


def _old_records(base: Path, n: int, size: int = 1000) -> list[Path]:
    out = []
    for i in range(n):
        d = base / f"landing-2020010{i + 1}T000000Z"
        d.mkdir(parents=True)
        (d / "events.jsonl").write_text("x" * size)
        out.append(d)
    return out


def test_records_are_on_by_default_and_the_oldest_are_rotated_out(tmp_path, monkeypatch) -> None:
    monkeypatch.setenv("XDG_STATE_HOME", str(tmp_path))
    monkeypatch.delenv("STATE_DIRECTORY", raising=False)
    base = tmp_path / "precland" / "records"
    old = _old_records(base, 3)
    seen: dict[str, object] = {}

    async def body(d: Daemon, fake: FakeAutopilot) -> None:
        await wait_for(lambda: ready(d))
        first = d.recorder.directory
        assert first.parent == base
        d.prune_thread.join(5.0)
        # 3 old + this one, at most 2 kept: the two oldest went, the open record stays
        assert list_records(base) == [old[2], first]
        fake.gcs_command(MAV_CMD_USER_1)
        await wait_for(lambda: fake.mode == OFFBOARD)
        await asyncio.sleep(0.3)
        fake.gcs_command(MAV_CMD_USER_2)
        await wait_for(lambda: not d.landing)
        await wait_for(lambda: d.recorder is not None and d.recorder.directory != first)  # the next core's record
        d.prune_thread.join(5.0)
        seen["landed"] = first

    cfg = dataclasses.replace(make_cfg(), record_max_count=2)
    assert cfg.record_dir == "auto"  # the default: no record_dir in the config
    run(_scenario(cfg, body))
    landed = seen["landed"]
    # the landing's record is kept, the last old one rotated out, the idle record deleted at shutdown
    assert sorted(base.glob("landing-*")) == [landed]
    names = [e.get("name") for e in read_events(landed) if e["kind"] == "event"]
    assert "landing_end" in names


def test_records_beyond_the_size_limit_are_deleted_oldest_first(tmp_path) -> None:
    old = _old_records(tmp_path, 3, size=600_000)

    async def body(d: Daemon, fake: FakeAutopilot) -> None:
        await wait_for(lambda: d.recorder is not None)
        d.prune_thread.join(5.0)
        # 1.8 MB of old records, 1 MB allowed: the two oldest go
        assert list_records(tmp_path) == [old[2], d.recorder.directory]

    cfg = dataclasses.replace(make_cfg(), record_dir=str(tmp_path), record_max_mb=1.0)
    run(_scenario(cfg, body))


def test_a_full_disk_costs_the_record_not_the_landing(tmp_path, caplog) -> None:
    caplog.set_level(logging.INFO)

    async def body(d: Daemon, fake: FakeAutopilot) -> None:
        await wait_for(lambda: ready(d))
        rec = d.recorder
        with rec._lock:  # every write from now on fails with ENOSPC
            rec._tlog = open("/dev/full", "wb", buffering=0)
            rec._events = open("/dev/full", "w", buffering=1)
        fake.gcs_command(MAV_CMD_USER_1)
        await wait_for(lambda: fake.mode == OFFBOARD)
        n = len(fake.setpoints)
        await asyncio.sleep(0.5)
        assert len(fake.setpoints) > n + 10  # still flying: setpoints at the control rate
        assert d.landing  # (the record stopped at the first failed write: rec.failed)
        fake.gcs_command(MAV_CMD_USER_2)
        await wait_for(lambda: not d.landing)

    cfg = dataclasses.replace(make_cfg(), record_dir=str(tmp_path))
    run(_scenario(cfg, body))
    warnings = [r for r in caplog.records if r.name == "precland.record" and r.levelno >= logging.WARNING]
    assert len(warnings) == 1, [r.getMessage() for r in warnings]
    assert "No space left on device" in warnings[0].getMessage() and "the landing goes on" in warnings[0].getMessage()
    assert not [r for r in caplog.records if r.levelno >= logging.ERROR]
