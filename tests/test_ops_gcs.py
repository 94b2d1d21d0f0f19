"""scripts/gcs against a fake vehicle + companion on free loopback ports."""

import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from companion.gcs import main as gcs_main, parse_udp_url
from companion.mavlink_codec import MavCodec, mavlink
from companion.signing import create_key_file

REPO = Path(__file__).resolve().parents[1]


def _free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


class FakeVehicle(threading.Thread):
    """Autopilot (1:1) + companion (1:191) on one UDP socket, like sitl's GCS link.

    ``mode="udpin"``: it sends to the GCS's listening port (as sitl does to 14550);
    ``mode="udpout"``: it listens and answers whoever spoke.  The companion answers
    COMMAND_LONG with ``result`` (+ a STATUSTEXT reason when DENIED); with ``key`` it
    refuses unsigned / wrongly signed commands (no answer at all, like the daemon).
    """

    def __init__(self, *, gcs_port=None, result=mavlink.MAV_RESULT_ACCEPTED, key=None, reason="no target GPS",
                 answer_on_try=0, final=None, final_after_s=0.8, autopilot=12, custom_mode=0, companion=True,
                 status=None, others=()):
        super().__init__(daemon=True)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.port = self.sock.getsockname()[1]
        self.gcs_addr = ("127.0.0.1", gcs_port) if gcs_port else None
        self.autopilot = MavCodec(1, 1)
        self.companion = MavCodec(1, 191, signing_key=key)
        self.rx = MavCodec(1, 191, signing_key=key)
        self.result, self.reason, self.answer_on_try = result, reason, answer_on_try
        self.commands = []
        self.stop = threading.Event()
        self.final, self.final_after_s = final, final_after_s  # long-running command: the final ACK
        self._final_at = None
        self.ap_kind, self.custom_mode, self.with_companion = autopilot, custom_mode, companion
        self.status = status  # callable -> messages the companion sends each beat (its status set)
        self.others = [MavCodec(s, c) for s, c in others]  # other systems on the link (a rover, another GCS)

    def _send(self, codec, msg):
        if self.gcs_addr:
            self.sock.sendto(codec.encode(msg), self.gcs_addr)

    def run(self):
        self.sock.settimeout(0.05)
        last_hb = 0.0
        while not self.stop.is_set():
            now = time.monotonic()
            if now - last_hb > 0.2:
                last_hb = now
                self._send(self.autopilot, mavlink.MAVLink_heartbeat_message(2, self.ap_kind, 0x81, self.custom_mode, 4, 3))
                for o in self.others:
                    self._send(o, mavlink.MAVLink_heartbeat_message(10, 8, 0, 0, 4, 3))
                if self.with_companion:
                    self._send(self.companion, mavlink.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3))
                    self._send(self.companion, mavlink.MAVLink_named_value_float_message(0, b"h_rel", 3.25))
                    for msg in (self.status() if self.status else []):
                        self._send(self.companion, msg)
            if self._final_at is not None and now >= self._final_at[0]:
                cmd = self._final_at[1]
                self._final_at = None
                if self.final != mavlink.MAV_RESULT_ACCEPTED:
                    self._send(self.companion, mavlink.MAVLink_statustext_message(4, b"landing failed: pad lost"))
                self._send(self.companion, mavlink.MAVLink_command_ack_message(cmd, self.final, 100, 0, 255, 190))
            try:
                data, addr = self.sock.recvfrom(65535)
            except socket.timeout:
                continue
            self.gcs_addr = addr
            for m in self.rx.decode_datagram(data):
                if m.get_type() != "COMMAND_LONG" or (m.target_system, m.target_component) != (1, 191):
                    continue
                if not self.with_companion:
                    continue  # no companion on this vehicle: nobody answers
                self.commands.append((m.command, m.param2, m.confirmation))
                if m.confirmation < self.answer_on_try:
                    continue  # lost ACK: the GCS must resend with confirmation + 1
                if self.result == mavlink.MAV_RESULT_DENIED:
                    text = f"land denied: {self.reason}".encode()
                    # MAVLink 2 chunking: 50-byte pieces sharing an id, the last one shorter
                    for k in range(0, len(text) + 1, 50):
                        self._send(self.companion, mavlink.MAVLink_statustext_message(4, text[k:k + 50], 7, k // 50))
                self._send(self.companion, mavlink.MAVLink_command_ack_message(m.command, self.result, 0, 0, 255, 190))
                if self.result == mavlink.MAV_RESULT_IN_PROGRESS and self.final is not None:
                    self._final_at = (time.monotonic() + self.final_after_s, m.command)

    def close(self):
        self.stop.set()
        self.join(timeout=2)
        self.sock.close()


@pytest.fixture
def vehicle_factory():
    made = []

    def make(**kw):
        v = FakeVehicle(**kw)
        v.start()
        made.append(v)
        return v

    yield make
    for v in made:
        v.close()


class _Out:
    def __init__(self):
        self.lines = []

    def write(self, s):
        self.lines.append(s)

    def flush(self):
        pass

    @property
    def text(self):
        return "".join(self.lines)


def test_land_udpin_accepted_sends_nav_land_param2_2(vehicle_factory):
    port = _free_udp_port()
    v = vehicle_factory(gcs_port=port)
    out = _Out()
    rc = gcs_main(["--url", f"udpin://127.0.0.1:{port}", "--timeout", "5", "land"], out=out)
    assert rc == 0, out.text
    assert v.commands[0] == (mavlink.MAV_CMD_NAV_LAND, 2.0, 0)
    assert "ACCEPTED" in out.text and "heartbeat 1:191 companion" in out.text


def test_abort_udpout_and_lost_ack_is_resent_with_confirmation(vehicle_factory):
    v = vehicle_factory(answer_on_try=1)
    out = _Out()
    rc = gcs_main(["abort", "--url", f"udpout://127.0.0.1:{v.port}", "--timeout", "5", "--ack-timeout", "0.5"], out=out)
    assert rc == 0, out.text
    assert [c[0] for c in v.commands] == [mavlink.MAV_CMD_USER_2] * 2
    assert [c[2] for c in v.commands] == [0, 1]


def test_denied_exits_nonzero_and_prints_the_reason(vehicle_factory):
    port = _free_udp_port()
    vehicle_factory(gcs_port=port, result=mavlink.MAV_RESULT_DENIED, reason="no camera")
    out = _Out()
    rc = gcs_main(["--url", f"udpin://127.0.0.1:{port}", "land"], out=out)
    assert rc == 1
    assert "DENIED" in out.text and "no camera" in out.text


def test_land_wait_follows_the_long_running_command_to_its_final_ack(vehicle_factory):
    IP, OK, FAILED = mavlink.MAV_RESULT_IN_PROGRESS, mavlink.MAV_RESULT_ACCEPTED, mavlink.MAV_RESULT_FAILED
    v = vehicle_factory(result=IP, final=OK)
    url = f"udpout://127.0.0.1:{v.port}"
    out = _Out()
    assert gcs_main(["land", "--url", url], out=out) == 0  # without --wait: IN_PROGRESS is success
    assert "IN_PROGRESS" in out.text and "ACCEPTED" not in out.text
    v2 = vehicle_factory(result=IP, final=OK)
    out = _Out()
    assert gcs_main(["land", "--url", f"udpout://127.0.0.1:{v2.port}", "--wait", "5"], out=out) == 0
    assert out.text.index("IN_PROGRESS") < out.text.index("ACCEPTED") and len(v2.commands) == 1  # no resends
    v3 = vehicle_factory(result=IP, final=FAILED)
    out = _Out()
    assert gcs_main(["land", "--url", f"udpout://127.0.0.1:{v3.port}", "--wait", "5"], out=out) == 1
    assert "FAILED" in out.text and "pad lost" in out.text
    v4 = vehicle_factory(result=IP, final=None)  # never finishes
    out = _Out()
    assert gcs_main(["land", "--url", f"udpout://127.0.0.1:{v4.port}", "--wait", "0.8"], out=out) == 3
    assert "no final COMMAND_ACK" in out.text


def test_long_chunked_denial_reason_is_printed_whole(vehicle_factory):
    port = _free_udp_port()
    reason = "timesync not converged (12 samples, sigma 3.1 ms > 2.0 ms); wait a few seconds and retry"
    vehicle_factory(gcs_port=port, result=mavlink.MAV_RESULT_DENIED, reason=reason)
    out = _Out()
    assert gcs_main(["--url", f"udpin://127.0.0.1:{port}", "land"], out=out) == 1
    assert f"land denied: {reason}" in out.text


def test_no_vehicle_and_no_ack_time_out(vehicle_factory):
    out = _Out()
    port = _free_udp_port()
    assert gcs_main(["--url", f"udpin://127.0.0.1:{port}", "--timeout", "0.5", "land"], out=out) == 3
    assert "no heartbeat" in out.text


def test_signing_signed_command_accepted_unsigned_refused(vehicle_factory, tmp_path):
    keyfile = tmp_path / "gcs.key"
    key = create_key_file(keyfile)
    v = vehicle_factory(key=key)
    out = _Out()
    url = f"udpout://127.0.0.1:{v.port}"
    assert gcs_main(["--url", url, "--signing-key", str(keyfile), "land"], out=out) == 0, out.text
    assert len(v.commands) == 1
    # without the key: the companion never sees a valid command, so no ACK -> timeout
    out = _Out()
    assert gcs_main(["--url", url, "--ack-timeout", "0.3", "--retries", "1", "land"], out=out) == 3
    assert len(v.commands) == 1 and "no COMMAND_ACK" in out.text
    # a world-readable key file is refused before anything is sent
    os.chmod(keyfile, 0o644)
    assert gcs_main(["--url", url, "--signing-key", str(keyfile), "land"], out=_Out()) == 2


def test_status_prints_heartbeats_and_named_values(vehicle_factory):
    port = _free_udp_port()
    vehicle_factory(gcs_port=port)
    out = _Out()
    assert gcs_main(["status", "--url", f"udpin://127.0.0.1:{port}", "--duration", "1.3"], out=out) == 0
    assert "heartbeat 1:191" in out.text and "h_rel=3.25" in out.text


def test_url_parsing():
    assert parse_udp_url("udpin://0.0.0.0:14550").mode == "in"
    assert parse_udp_url("udpout:127.0.0.1:14550") == parse_udp_url("udpout://127.0.0.1:14550")
    assert parse_udp_url("udp://:14550").host == "0.0.0.0"
    for bad in ["tcp://x:1", "udpin://x", "udpout://:14550", "14550", "udpin://h:99999"]:
        with pytest.raises(ValueError):
            parse_udp_url(bad)


def test_script_help_and_bad_url():
    r = subprocess.run([sys.executable, str(REPO / "scripts" / "gcs"), "--help"], capture_output=True, text=True, timeout=30)
    assert r.returncode == 0 and "land" in r.stdout and "--signing-key" in r.stdout
    r = subprocess.run([sys.executable, str(REPO / "scripts" / "gcs"), "--url", "serial:///dev/x", "land"],
                       capture_output=True, text=True, timeout=30)
    assert r.returncode == 2 and "udpin" in r.stderr


def test_qgc_actions_file_sends_the_same_commands_as_scripts_gcs():
    import json

    spec = json.loads((REPO / "docs" / "qgc-precland-actions.json").read_text())
    assert spec["fileType"] == "MavlinkActions" and spec["version"] == 1
    by_cmd = {a["mavCmd"]: a for a in spec["actions"]}
    assert set(by_cmd) == {mavlink.MAV_CMD_NAV_LAND, mavlink.MAV_CMD_USER_2}
    assert all(a["compId"] == 191 and a["label"] and a["description"] for a in spec["actions"])
    assert by_cmd[mavlink.MAV_CMD_NAV_LAND]["param2"] == 2


# ------------------------------------------------------------------ issue 14: what the operator reads
def test_final_ack_names_come_from_the_mavlink_spec_not_pymavlink():
    """(5) pymavlink 2.4.50 has no MAV_RESULT_CANCELLED (6): the companion's answer to an abort."""
    v = vehicle_factory_once(result=mavlink.MAV_RESULT_IN_PROGRESS, final=6)
    try:
        out = _Out()
        assert gcs_main(["land", "--url", f"udpout://127.0.0.1:{v.port}", "--wait", "5"], out=out) == 1
        assert "COMMAND_ACK MAV_CMD_NAV_LAND: CANCELLED" in out.text and "RESULT_6" not in out.text, out.text
    finally:
        v.close()
    from companion.mav_names import result_name

    assert [result_name(r) for r in (0, 2, 4, 5, 6, 9)] == [
        "ACCEPTED", "DENIED", "FAILED", "IN_PROGRESS", "CANCELLED", "COMMAND_UNSUPPORTED_MAV_FRAME"]


def vehicle_factory_once(**kw):
    v = FakeVehicle(**kw)
    v.start()
    return v


@pytest.mark.parametrize("autopilot, custom_mode, name", [
    (12, 50593792, "AUTO.LOITER"), (12, 393216, "OFFBOARD"), (12, 100925440, "AUTO.LAND"),
    (3, 20, "GUIDED_NOGPS"), (3, 5, "LOITER"), (3, 9, "LAND")])
def test_heartbeats_show_flight_mode_names_and_only_our_vehicle(vehicle_factory, autopilot, custom_mode, name):
    """(7) mode names for both autopilots instead of custom_mode 50593792; other systems are not printed."""
    port = _free_udp_port()
    vehicle_factory(gcs_port=port, autopilot=autopilot, custom_mode=custom_mode, others=[(2, 1), (42, 190)])
    out = _Out()
    assert gcs_main(["status", "--url", f"udpin://127.0.0.1:{port}", "--duration", "0.8"], out=out) == 0
    assert f"armed, mode {name}" in out.text, out.text
    assert "custom_mode" not in out.text and "heartbeat 2:" not in out.text and "heartbeat 42:" not in out.text


def test_silence_says_whether_the_companion_was_heard_and_if_signing_is_the_cause(vehicle_factory, tmp_path):
    """(7) no answer: was 1:191 heard? does it sign (we do not), or does our key not match?"""
    port = _free_udp_port()
    vehicle_factory(gcs_port=port, companion=False, others=[(2, 1)])
    out = _Out()
    assert gcs_main(["--url", f"udpin://127.0.0.1:{port}", "--ack-timeout", "0.2", "--retries", "0", "land"], out=out) == 3
    assert "no heartbeat from the companion 1:191 was seen (heard 1:1, 2:1)" in out.text, out.text
    key = create_key_file(tmp_path / "k.key")
    v = vehicle_factory(key=key)
    out = _Out()
    assert gcs_main(["--url", f"udpout://127.0.0.1:{v.port}", "--ack-timeout", "0.3", "--retries", "0", "land"], out=out) == 3
    assert "signs its messages" in out.text and "--signing-key" in out.text, out.text
    create_key_file(tmp_path / "other.key")
    out = _Out()
    assert gcs_main(["--url", f"udpout://127.0.0.1:{v.port}", "--signing-key", str(tmp_path / "other.key"),
                     "--ack-timeout", "0.3", "--retries", "0", "land"], out=out) == 3
    assert "do not match --signing-key" in out.text, out.text


def test_a_second_listener_on_the_same_port_is_refused_not_silently_shared():
    """(7) two scripts/gcs on udp 14550: the second must fail loudly (it would miss the vehicle's datagrams)."""
    from companion.gcs import UdpLink

    port = _free_udp_port()
    first = UdpLink(f"udpin://127.0.0.1:{port}", MavCodec(255, 190))
    try:
        r = subprocess.run([sys.executable, str(REPO / "scripts" / "gcs"), "status", "--url", f"udpin://127.0.0.1:{port}",
                            "--duration", "0.5"], capture_output=True, text=True, timeout=30)
        assert r.returncode == 2, r.stdout + r.stderr
        assert f"UDP port {port} is already bound by another program" in r.stderr
    finally:
        first.close()


def _status_set(phase="TRACKING", reason="aligned: horizontal error 0.21 m < 0.30 m, descending"):
    from companion import status_wire

    status = {"phase_time_s": 1012.5, "height_m": 2.41, "horiz_err_m": 0.18, "rel_accepted": 312, "rel_rejected": 4,
              "pad_seen_age_s": 0.05, "wind_x_mps": 0.0, "wind_y_mps": 2.0, "dist_to_target_m": 1.2, "t_s": 1012.0}
    text = status_wire.status_text(phase, reason).encode()
    chunks = [text] if len(text) <= 50 else [text[i:i + 50] for i in range(0, len(text), 50)]  # as the daemon sends
    ident = 0 if len(chunks) == 1 else 9
    return lambda: status_wire.encode(status, phase, 0, 0) + [
        mavlink.MAVLink_statustext_message(7, c, ident, i) for i, c in enumerate(chunks)]


def test_status_shows_phase_reason_and_operator_figures_in_readable_units(vehicle_factory):
    """(6) phase + reason although the phase does not change in the window; height above the pad,
    horizontal error, estimator health, time in phase; no %g numbers, no names cut to 10 characters."""
    port = _free_udp_port()
    vehicle_factory(gcs_port=port, status=_status_set())
    out = _Out()
    assert gcs_main(["status", "--url", f"udpin://127.0.0.1:{port}", "--duration", "1.5"], out=out) == 0
    line = [ln for ln in out.text.splitlines() if ln.startswith("status: ")][-1]
    assert line.startswith("status: DESCENT 1012.5 s") is False and line.startswith("status: TRACKING 1012.5 s"), line
    for want in ("height 2.41 m above pad (vision)", "error 0.18 m", "1.2 m to target GPS", "pad seen 0.05 s ago",
                 "fixes 312 accepted / 4 rejected (1 % rejected)", "wind 2.0 m/s",
                 "reason: aligned: horizontal error 0.21 m < 0.30 m, descending"):
        assert want in line, (want, line)
    assert "e+" not in out.text and "dist_to_ta" not in out.text and "precland status:" not in out.text


def test_land_wait_prints_a_progress_line_at_least_every_2_s(vehicle_factory):
    """(8) between phase changes a landing is quiet for tens of seconds: show where it is."""
    v = vehicle_factory(result=mavlink.MAV_RESULT_IN_PROGRESS, final=mavlink.MAV_RESULT_ACCEPTED, final_after_s=5.0,
                        status=_status_set("DESCENT", "aligned"))
    out = _Out()
    t0 = time.monotonic()
    assert gcs_main(["land", "--url", f"udpout://127.0.0.1:{v.port}", "--wait", "20"], out=out) == 0
    waited = time.monotonic() - t0
    progress = [ln for ln in out.text.splitlines() if ln.startswith("progress: ")]
    assert len(progress) >= int(waited / 2.0) - 1 >= 1, out.text
    assert all("DESCENT" in ln and "height 2.41 m above pad" in ln for ln in progress), progress
