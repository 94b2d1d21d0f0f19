"""Helpers for tests that run ``python -m sitl`` as a separate process on loopback UDP.

``run_sitl`` starts it on free ports and always kills it; ``MavClient`` is a small
pymavlink-codec UDP client bound where a link sends (udpin, as MAVSDK / a GCS).
"""

from __future__ import annotations

import contextlib
import socket
import subprocess
import sys
import time
from dataclasses import dataclass
from typing import Iterator

from companion.mavlink_codec import MavCodec, mavlink


def _sitl_flags() -> set[str]:
    """Option strings ``python -m sitl`` accepts (extensions such as the camera add some)."""
    from sitl.__main__ import build_parser

    return {o for a in build_parser()._actions for o in a.option_strings}


def free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


@dataclass
class SitlProc:
    proc: subprocess.Popen
    api_port: int
    gcs_port: int

    def alive(self) -> bool:
        return self.proc.poll() is None


@contextlib.contextmanager
def run_sitl(flavour: str = "px4", scenario: str = "thesis", seed: int = 0, extra: tuple[str, ...] = (),
             stdin: bool = False) -> Iterator[SitlProc]:
    api, gcs = free_udp_port(), free_udp_port()
    cmd = [sys.executable, "-m", "sitl", "--flavour", flavour, "--scenario", scenario, "--seed", str(seed),
           "--api-port", str(api), "--gcs-port", str(gcs), "--api-local-port", "0", "--gcs-local-port", "0",
           *extra]
    if not stdin:
        cmd.append("--no-console")
    if "--no-camera" in _sitl_flags():  # these tests need no frames (and the camera's TCP port is fixed)
        cmd.append("--no-camera")
    proc = subprocess.Popen(cmd, stdin=subprocess.PIPE if stdin else subprocess.DEVNULL,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        yield SitlProc(proc, api, gcs)
    finally:
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=5)
        for f in (proc.stdout, proc.stderr, proc.stdin):
            if f is not None:
                with contextlib.suppress(Exception):
                    f.close()


class MavClient:
    """A MAVLink peer listening on ``port`` (where a sitl link sends); replies go to the sender."""

    def __init__(self, port: int, sysid: int = 255, compid: int = 190) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", port))
        self.sock.settimeout(0.05)
        self.codec = MavCodec(sysid, compid)
        self.sysid, self.compid = sysid, compid
        self.peer: tuple[str, int] | None = None
        self.seen: list = []

    def close(self) -> None:
        self.sock.close()

    def wait_peer(self, timeout: float = 30.0) -> tuple[str, int]:
        t_end = time.monotonic() + timeout
        while self.peer is None and time.monotonic() < t_end:
            self.recv_all(0.1)
        assert self.peer is not None, "sitl never sent anything"
        return self.peer

    def recv_all(self, duration: float) -> list:
        out = []
        t_end = time.monotonic() + duration
        while time.monotonic() < t_end:
            try:
                data, addr = self.sock.recvfrom(65535)
            except socket.timeout:
                continue
            self.peer = addr
            out.extend(self.codec.decode_datagram(data))
        self.seen.extend(out)
        return out

    def send(self, msg) -> None:
        assert self.peer is not None
        self.sock.sendto(self.codec.encode(msg), self.peer)

    def send_raw(self, data: bytes) -> None:
        assert self.peer is not None
        self.sock.sendto(data, self.peer)

    def wait_for(self, mtype: str, timeout: float = 5.0, cond=lambda m: True):
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            for m in self.recv_all(0.05):
                if m.get_type() == mtype and cond(m):
                    return m
        return None

    def command(self, cmd: int, *params: float, target_comp: int = 1, timeout: float = 3.0, tries: int = 3):
        """COMMAND_LONG and its ACK; resent (confirmation + 1) when no ACK comes, as GCSs do."""
        p = list(params) + [0.0] * (7 - len(params))
        for confirmation in range(tries):
            self.send(mavlink.MAVLink_command_long_message(1, target_comp, cmd, confirmation, *p))
            ack = self.wait_for("COMMAND_ACK", timeout, lambda m: m.command == cmd)
            if ack is not None:
                return ack
        return None

    def heartbeat(self) -> None:
        self.send(mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                                                    mavlink.MAV_STATE_ACTIVE, 3))
