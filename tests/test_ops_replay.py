"""scripts/replay re-runs a core on a flight record and reproduces its setpoints (or says it does not)."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from companion.flight_record import FlightRecorder, RecordingLander, read_events
from companion.frames import R_e_q_to_mavlink_quat
from companion.mavlink_codec import MavCodec, mavlink
from companion.replay import RecordError, format_report, replay
from estimation.measurements import AttitudeSample, FrameMiss, PadObservation, Phase, Setpoint

REPO = Path(__file__).resolve().parents[1]


class StatefulFake:
    """A deterministic core with memory: its setpoints depend on every input and their order."""

    def __init__(self, gain=0.1):
        self.gain = gain
        self.acc = np.zeros(3)
        self.last_att = None
        self.phase = Phase.IDLE

    def on_attitude(self, s):
        self.last_att = s.R_e_q
        self.acc = 0.9 * self.acc + 0.1 * s.R_e_q.as_rotvec()

    def on_frame_detections(self, obs):
        if isinstance(obs, PadObservation):
            self.acc += self.gain * obs.p_rel_q0_m

    def start(self, t):
        if self.last_att is None:
            return False, "no attitude"
        self.phase = Phase.TRACKING
        return True, "ok"

    def abort(self, t, reason):
        self.phase = Phase.ABORT

    def status(self):
        return {"acc_x": float(self.acc[0])}

    def step(self, t):
        roll, pitch = float(np.tanh(self.acc[0])), float(np.tanh(self.acc[1]))
        R = Rotation.from_euler("ZYX", [0.3, pitch, roll])
        return Setpoint(t, roll, pitch, 0.0, 0.5 + 0.1 * float(np.tanh(self.acc[2])), self.phase,
                        R_e_q_target=R, active=self.phase != Phase.ABORT)


def _fly_and_record(tmp_path, gain=0.1, seed=3, autopilot="px4", thrust_mode="thrust", log_mode=True):
    from companion.telemetry import ardupilot_climb_thrust

    rng = np.random.default_rng(seed)
    rec = FlightRecorder(tmp_path / "rec", t_s=0.0, autopilot=autopilot, lander_config={"gain": gain}, auto_flush=False)
    if log_mode:
        rec.event(0.0, "thrust_mode", mode=thrust_mode)
    codec = MavCodec(1, 191)
    t_clock = [0.0]
    lander = RecordingLander(StatefulFake(gain), rec, clock=lambda: t_clock[0])
    boot_ms = 0
    for i in range(300):
        t = i * 0.01
        t_clock[0] = t
        lander.on_attitude(AttitudeSample(t, Rotation.from_rotvec(rng.normal(0, 0.05, 3)), np.zeros(3)))
        if i % 3 == 0:
            if rng.random() < 0.7:
                lander.on_frame_detections(PadObservation(t - 0.03, rng.normal(0, 1, 3), np.eye(3) * 1e-3, Rotation.identity()))
            else:
                lander.on_frame_detections(FrameMiss(t - 0.03))
        if i == 20:
            lander.start(t)
        if i % 2 == 0 and i > 0:
            sp = lander.step(t)
            t_clock[0] = t + 0.0005  # the frame goes out just after the step was recorded
            if sp.active:
                thrust = sp.thrust_norm if thrust_mode == "thrust" else ardupilot_climb_thrust(sp.climb_rate_mps, 2.5, 1.5)
                msg = mavlink.MAVLink_set_attitude_target_message(
                    boot_ms, 1, 1, 0b111, R_e_q_to_mavlink_quat(sp.R_e_q_target), 0, 0, 0, thrust)
                rec.mavlink_out(t_clock[0], codec.encode(msg))
        if i == 280:
            lander.abort(t, "gcs abort")
    rec.close()
    return tmp_path / "rec"


def test_replay_reproduces_recorded_setpoints_and_wire(tmp_path):
    record = _fly_and_record(tmp_path)
    rep = replay(record, lander_factory=lambda h: StatefulFake(h["lander_config"]["gain"]))
    assert rep.steps == 149 and rep.inputs == 400
    # exact up to the quaternion re-normalisation of a JSON round trip (~1e-16)
    assert rep.worst() < 1e-12 and rep.phase_mismatches == 0 and rep.start_mismatches == 0
    assert rep.wire_compared == 140  # active steps: i = 2, 4, ... 280 (abort at 280)
    assert max(rep.wire_max_diff.values()) < 1e-6  # float32 quaternion / thrust on the wire
    assert rep.reproduced()
    assert "REPRODUCED" in format_report(rep, 1e-6)


def test_wire_thrust_is_read_as_the_daemon_meant_it(tmp_path):
    factory = lambda h: StatefulFake(h["lander_config"]["gain"])  # noqa: E731
    record = _fly_and_record(tmp_path / "a", autopilot="ardupilot", thrust_mode="climb_rate")
    rep = replay(record, lander_factory=factory)
    assert rep.reproduced() and rep.wire_compared == 140
    # the same wire read as normalized thrust would not match: the mode matters
    with open(record / "events.jsonl") as f:
        lines = [l for l in f if '"thrust_mode"' not in l]
    (record / "events.jsonl").write_text("".join(lines))
    rep = replay(record, lander_factory=factory)
    assert any("thrust not compared" in n for n in rep.notes) and rep.wire_max_diff["thrust"] == 0.0
    # a climb-rate wire replayed as if it were normalized thrust is caught
    record = _fly_and_record(tmp_path / "b", autopilot="ardupilot", thrust_mode="climb_rate", log_mode=False)
    (record / "events.jsonl").write_text(
        (record / "events.jsonl").read_text().replace('"autopilot":"ardupilot"', '"autopilot":"px4"', 1))
    rep = replay(record, lander_factory=factory)
    assert rep.wire_max_diff["thrust"] > 1e-3 and not rep.reproduced()


def test_replay_detects_a_different_core(tmp_path):
    record = _fly_and_record(tmp_path)
    rep = replay(record, lander_factory=lambda h: StatefulFake(gain=0.11))  # not the core that flew
    assert not rep.reproduced()
    assert rep.worst() > 1e-3 and rep.first_mismatch_t is not None
    assert "NOT REPRODUCED" in format_report(rep, 1e-6)


def test_replay_detects_inputs_that_bypassed_the_recorder(tmp_path):
    record = _fly_and_record(tmp_path)
    events = list(read_events(record))
    # drop one detection: as if the daemon had fed the core without recording it
    i = next(k for k, e in enumerate(events) if e["kind"] == "detection" and e["type"] == "PadObservation")
    with open(record / "events.jsonl", "w") as f:
        for k, e in enumerate(events):
            if k != i:
                f.write(json.dumps(e) + "\n")
    rep = replay(record, lander_factory=lambda h: StatefulFake(h["lander_config"]["gain"]))
    assert not rep.reproduced() and rep.worst() > 0


def test_bad_records_are_refused(tmp_path):
    (tmp_path / "empty").mkdir()
    (tmp_path / "empty" / "events.jsonl").write_text("")
    with pytest.raises(RecordError):
        replay(tmp_path / "empty", lander_factory=lambda h: StatefulFake())
    (tmp_path / "v9").mkdir()
    (tmp_path / "v9" / "events.jsonl").write_text('{"kind": "header", "v": 9, "t": 0}\n')
    with pytest.raises(RecordError, match="schema v9"):
        replay(tmp_path / "v9", lander_factory=lambda h: StatefulFake())
    r = subprocess.run([sys.executable, str(REPO / "scripts" / "replay"), str(tmp_path / "nope")],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "replay:" in r.stderr


def test_idle_record_is_nothing_to_replay_not_a_failure(tmp_path):
    rec = FlightRecorder(tmp_path / "idle", t_s=0.0, lander_config={"gain": 0.1}, auto_flush=False)
    rec.sample(0.1, AttitudeSample(0.1, Rotation.identity(), np.zeros(3)))
    rec.close()
    rep = replay(tmp_path / "idle", lander_factory=lambda h: StatefulFake())
    assert rep.steps == 0 and not rep.reproduced()
    assert "NOTHING TO REPLAY" in format_report(rep, 1e-6)


def test_record_cut_short_by_a_kill_replays_up_to_its_last_line(tmp_path):
    """SIGKILL mid-landing (or a full disk): events.jsonl ends in a torn line with no footer while the
    tlog, flushed at another moment, holds setpoints whose steps were lost.  The record is still
    readable and replays exactly up to its last line; the wire beyond it is not compared."""
    record = _fly_and_record(tmp_path)
    ev = record / "events.jsonl"
    lines = ev.read_text().splitlines(keepends=True)
    cut = len(lines) // 2
    ev.write_text("".join(lines[:cut]) + lines[cut][: len(lines[cut]) // 2])  # torn mid-line, no footer
    rep = replay(record, lander_factory=lambda h: StatefulFake(h["lander_config"]["gain"]))
    assert 0 < rep.steps < 149
    assert rep.wire_beyond_end > 0 and rep.wire_compared <= rep.steps
    assert any("cut short" in n for n in rep.notes)
    assert rep.worst() < 1e-12 and max(rep.wire_max_diff.values()) < 1e-6
    assert rep.reproduced()
    text = format_report(rep, 1e-6)
    assert "after the record's last line not compared" in text and "NOT REPRODUCED" not in text
