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
                 answer_on_try=0, final=None, final_after_s=0.8):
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
                self._send(self.autopilot, mavlink.MAVLink_heartbeat_message(2, 12, 0x81, 0, 4, 3))
                self._send(self.companion, mavlink.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3))
                self._send(self.companion, mavlink.MAVLink_named_value_float_message(0, b"h_rel", 3.25))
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
    assert "ACCEPTED" in out.text and "heartbeat sys 1 comp 191" in out.text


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
    assert "comp 191" in out.text and "h_rel=3.25" in out.text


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
