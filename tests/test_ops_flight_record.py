"""Flight records: .tlog readable by pymavlink, JSONL round trip, durability after a kill."""

import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from companion.flight_record import (
    FlightRecorder,
    RecordingLander,
    decode,
    encode,
    read_events,
    read_tlog,
)
from companion.mavlink_codec import MavCodec, mavlink
from estimation.measurements import (
    AttitudeSample,
    FrameMiss,
    PadObservation,
    Phase,
    RangeSample,
    Setpoint,
    TargetGpsSample,
)


def _hb():
    return mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, 0, 0, 4, 3)


def _att_target(i):
    return mavlink.MAVLink_set_attitude_target_message(i, 1, 1, 0b111, [1.0, 0.0, 0.0, 0.0], 0, 0, 0, 0.5 + i * 1e-3)


def test_tlog_is_readable_by_pymavlink_mavutil_with_counts_and_types(tmp_path):
    ap = MavCodec(1, 1)
    comp = MavCodec(1, 191, signing_key=bytes(range(32)))  # signed outgoing frames must be logged intact
    rx = MavCodec(1, 191)
    t0 = 1000.0
    rec = FlightRecorder(tmp_path / "r", t_s=t0, mono_to_unix_s=1.7e9, auto_flush=False)
    for i in range(20):
        for m in rx.decode_datagram(ap.encode(_hb())):
            rec.mavlink_in(t0 + 0.1 * i, m)
        rec.mavlink_out(t0 + 0.1 * i + 0.01, comp.encode(_att_target(i)))
    rec.close()

    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(str(tmp_path / "r" / "flight.tlog"))
    got = []
    while True:
        m = conn.recv_match()
        if m is None:
            break
        got.append((m.get_type(), m.get_srcComponent(), round(m._timestamp - 1.7e9, 3)))
    assert len(got) == 40
    assert [g[0] for g in got[:4]] == ["HEARTBEAT", "SET_ATTITUDE_TARGET", "HEARTBEAT", "SET_ATTITUDE_TARGET"]
    assert got[3][1] == 191 and got[2][1] == 1
    assert got[-1][2] == pytest.approx(t0 + 1.91)  # timestamps: monotonic + offset, microsecond resolution

    # our own reader agrees, and sees the thrust values that were sent
    ours = read_tlog(tmp_path / "r")
    thrusts = [m.thrust for _, m in ours if m.get_type() == "SET_ATTITUDE_TARGET"]
    assert thrusts == pytest.approx([0.5 + i * 1e-3 for i in range(20)], abs=1e-6)


def test_samples_detections_setpoints_round_trip_exactly():
    R = Rotation.from_euler("xyz", [0.1, -0.2, 1.3])
    objs = [
        AttitudeSample(1.25, R, np.array([0.01, 0.02, -0.3])),
        TargetGpsSample(2.0, np.array([1.0, 2.0, 0.0]), None),
        RangeSample(2.1, None),
        PadObservation(3.0, np.array([0.1, -0.2, -4.0]), np.eye(3) * 1e-3, R, n_tags=2, frame_id=7),
        FrameMiss(3.1, 8),
        Setpoint(3.2, 0.01, -0.02, 0.0, 0.55, Phase.TRACKING, "ok", R, 0.1, True, {"nis": 1.5}),
    ]
    for o in objs:
        back = decode(type(o).__name__, json.loads(json.dumps(encode(o))))
        for k, v in vars(o).items():
            w = getattr(back, k)
            if isinstance(v, Rotation):
                assert np.allclose(v.as_quat(), w.as_quat(), atol=1e-15)
            elif isinstance(v, np.ndarray):
                assert np.array_equal(v, w)
            else:
                assert v == w, k
    with pytest.raises(ValueError):
        decode("NoSuchType", {})


class _FakeLander:
    def __init__(self):
        self.calls = []
        self.phase = Phase.IDLE

    def on_attitude(self, s):
        self.calls.append(("att", s.t_s))

    def on_frame_detections(self, o):
        self.calls.append(("det", o.t_capture_s))

    def start(self, t):
        self.phase = Phase.RENDEZVOUS
        return True, "ok"

    def abort(self, t, reason):
        self.phase = Phase.ABORT

    def step(self, t):
        return Setpoint(t, 0.0, 0.0, 0.0, 0.5, self.phase)

    def status(self):
        return {"h_m": 3.0}

    def attitude_at(self, t):
        return None


def test_recording_lander_records_in_call_order_and_forwards(tmp_path):
    clock = iter(np.arange(100.0, 200.0, 0.01)).__next__
    fake = _FakeLander()
    rec = FlightRecorder(tmp_path / "r", t_s=99.0, autopilot="ardupilot", lander_config={"k": 1}, auto_flush=False)
    lander = RecordingLander(fake, rec, clock=lambda: float(clock()))
    lander.on_attitude(AttitudeSample(1.0, Rotation.identity(), np.zeros(3)))
    lander.on_frame_detections(FrameMiss(0.9, 1))
    assert lander.start(1.0) == (True, "ok")
    sp = lander.step(1.02)
    lander.abort(1.04, "gcs abort")
    assert lander.attitude_at(1.0) is None and lander.phase == Phase.ABORT  # forwarded
    assert sp.thrust_norm == 0.5
    rec.event(101.0, "mode_change", mode="POSCTL")
    rec.close()
    kinds = [(r["kind"], r.get("type") or r.get("cmd") or r.get("name")) for r in read_events(tmp_path / "r")]
    assert kinds == [
        ("header", None), ("sample", "AttitudeSample"), ("detection", "FrameMiss"), ("command", "start"),
        ("setpoint", None), ("state", None), ("command", "abort"), ("event", "mode_change"), ("footer", None),
    ]
    recs = list(read_events(tmp_path / "r"))
    assert recs[0]["autopilot"] == "ardupilot" and recs[0]["lander_config"] == {"k": 1} and recs[0]["v"] == 1
    assert recs[4]["arg_t"] == 1.02 and recs[4]["data"]["phase"] == "RENDEZVOUS"
    assert recs[5]["status"] == {"h_m": 3.0}
    assert fake.calls == [("att", 1.0), ("det", 0.9)]


def test_torn_last_line_and_frame_are_skipped(tmp_path):
    rec = FlightRecorder(tmp_path / "r", t_s=0.0, auto_flush=False)
    rec.event(0.1, "x")
    rec.mavlink_out(0.1, MavCodec(1, 191).encode(_hb()))
    rec.close()
    with open(tmp_path / "r" / "events.jsonl", "a") as f:
        f.write('{"kind": "event", "t": 0.2, "na')
    with open(tmp_path / "r" / "flight.tlog", "ab") as f:
        f.write(b"\x00" * 8 + MavCodec(1, 191).encode(_hb())[:9])
    assert [r["kind"] for r in read_events(tmp_path / "r")] == ["header", "event", "footer"]
    assert len(read_tlog(tmp_path / "r")) == 1


def test_close_without_keep_removes_the_record(tmp_path):
    rec = FlightRecorder.create(tmp_path, t_s=0.0)
    d = rec.directory
    assert d.name.startswith("landing-") and d.parent == tmp_path
    rec2 = FlightRecorder.create(tmp_path, t_s=0.0)
    assert rec2.directory != d  # two records in the same second get distinct directories
    rec.close(keep=False)
    rec2.close()
    assert not d.exists() and (rec2.directory / "flight.tlog").exists()


WRITER = textwrap.dedent(
    """
    import sys, time
    from companion.flight_record import FlightRecorder
    from companion.mavlink_codec import MavCodec, mavlink
    rec = FlightRecorder(sys.argv[1], t_s=time.monotonic(), flush_interval_s=0.5)
    codec = MavCodec(1, 191)
    hb = mavlink.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3)
    n = 0
    t_end = time.monotonic() + 0.6
    while time.monotonic() < t_end:   # write for 0.6 s at ~200 Hz, then stop writing and hang
        now = time.monotonic()
        rec.mavlink_out(now, codec.encode(hb))
        rec.event(now, "tick", n=n)
        n += 1
        time.sleep(0.005)
    print(n, flush=True)
    time.sleep(60)  # hung: only the background flusher can save the last writes
    """
)


def test_data_is_on_disk_within_the_flush_interval_after_sigkill(tmp_path):
    proc = subprocess.Popen([sys.executable, "-c", WRITER, str(tmp_path / "r")], stdout=subprocess.PIPE, text=True)
    try:
        n = int(proc.stdout.readline())
        time.sleep(1.0)  # the contract: a crash loses at most 1 s (flush interval 0.5 s)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
    ticks = [r for r in read_events(tmp_path / "r") if r["kind"] == "event"]
    assert n > 20 and len(ticks) == n  # nothing lost: not even the writes after the last write-time flush
    assert len(read_tlog(tmp_path / "r")) == n


def test_raw_datagrams_with_garbage_or_several_frames_keep_the_tlog_readable(tmp_path):
    """The daemon taps raw datagrams; garbage injected on the wire must not corrupt the tlog.

    The tlog holds exactly the frames a receiver's codec accepts from each datagram.
    """
    ap = MavCodec(1, 1)
    reference = MavCodec(0, 0)
    rng = np.random.default_rng(1)
    rec = FlightRecorder(tmp_path / "r", t_s=0.0, mono_to_unix_s=1.7e9, auto_flush=False)
    expected = []
    for i in range(50):
        t = 0.02 * i
        a, b = ap.encode(_hb()), ap.encode(_att_target(i))
        kind = i % 5
        if kind == 0:
            data = a + b  # two frames in one datagram
        elif kind == 1:
            data = bytes(rng.integers(0, 256, 30, dtype=np.uint8)) + a  # garbage first
        elif kind == 2:
            data = a[:7]  # torn frame alone
        elif kind == 3:
            bad = bytearray(b)
            bad[12] ^= 0x55  # mutated payload, length intact: CRC fails
            data = bytes(bad)
        else:
            data = a
        expected += [m.get_type() for m in reference.decode_datagram(data)]
        rec.mavlink_in(t, data)
    rec.close()
    assert rec.counts["garbage_datagrams"] >= 20
    assert expected.count("HEARTBEAT") >= 25 and expected.count("SET_ATTITUDE_TARGET") == 10

    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(str(tmp_path / "r" / "flight.tlog"))
    types = []
    while (m := conn.recv_match()) is not None:
        types.append(m.get_type())
    assert types == expected  # no BAD_DATA, nothing lost after a corrupt datagram
    assert [m.get_type() for _, m in read_tlog(tmp_path / "r")] == expected


def test_records_are_ordered_by_sequence_so_a_clock_stepped_back_does_not_prune_the_newest(tmp_path, monkeypatch):
    """Issue 13 (the system clock stepped by an hour): a record made after the wall clock went back an
    hour has the earlier stamp, but it is the newest; pruning to one record keeps it."""
    import time as _time

    from companion.flight_record import list_records, prune_records

    legacy = tmp_path / "landing-20200101T000000Z"  # a record from before the sequence number
    legacy.mkdir()
    first = FlightRecorder.create(tmp_path, t_s=0.0)
    first.close()
    real_gmtime, real_time = _time.gmtime, _time.time
    monkeypatch.setattr(_time, "gmtime", lambda *a: real_gmtime(real_time() - 3600.0))  # the clock 1 h back
    second = FlightRecorder.create(tmp_path, t_s=0.0)
    second.close()
    assert second.directory.name.split("-", 2)[2] < first.directory.name.split("-", 2)[2]  # stamp went back
    assert list_records(tmp_path) == [legacy, first.directory, second.directory]
    deleted = prune_records(tmp_path, max_total_bytes=10**9, max_count=1)
    assert deleted == [legacy, first.directory]
    assert list_records(tmp_path) == [second.directory]
