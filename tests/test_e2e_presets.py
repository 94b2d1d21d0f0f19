"""The stable interface: `python -m sitl --flavour F --scenario S` and `python -m companion --config
config/sitl-F.yaml` find each other on loopback with no other flag (the fixed default ports), and a GCS
on udp 14550 sees the companion through sitl's router."""

from __future__ import annotations

import subprocess
import sys

import pytest

from companion import procs

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(120), pytest.mark.xdist_group("fixed_ports")]


def _wait_default_ports_free(timeout_s: float = 20.0) -> None:
    """The presets' fixed ports (UDP 14540 / 14550, TCP 5600) may still be held for a moment
    by processes of an earlier test on this machine; wait for them, then fail by name."""
    import socket
    import time

    t_end = time.monotonic() + timeout_s
    while True:
        busy = []
        for kind, port in ((socket.SOCK_DGRAM, 14540), (socket.SOCK_DGRAM, 14550), (socket.SOCK_STREAM, 5600)):
            s = socket.socket(socket.AF_INET, kind)
            try:
                if kind == socket.SOCK_STREAM:
                    s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
                s.bind(("0.0.0.0", port))
            except OSError:
                busy.append(port)
            finally:
                s.close()
        if not busy:
            return
        if time.monotonic() > t_end:
            raise AssertionError(f"default ports {busy} held by another process on this machine")
        time.sleep(0.2)


def _udp_port_holders(port: int) -> list[str]:
    """Who holds a UDP port on this machine ("pid cmdline"), read from /proc, for the failure message."""
    import os
    from pathlib import Path

    inodes = set()
    for table in ("/proc/net/udp", "/proc/net/udp6"):
        try:
            rows = Path(table).read_text().splitlines()[1:]
        except OSError:
            continue
        for row in rows:
            cols = row.split()
            if len(cols) > 9 and int(cols[1].rsplit(":", 1)[1], 16) == port:
                inodes.add(f"socket:[{cols[9]}]")
    holders = []
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            if any(os.readlink(f"/proc/{pid}/fd/{fd}") in inodes for fd in os.listdir(f"/proc/{pid}/fd")):
                cmd = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
                holders.append(f"{pid} {cmd.strip()}")
        except OSError:
            continue
    return holders or [f"unknown ({len(inodes)} socket(s), owner not readable)"]


# CI once saw the companion refused 14540 ("Address already in use") within a second of the port
# being free, held by something outside this module's group. The fixed ports are the machine's, not
# the test's: name the holder, wait for the port again, and try again (at most twice more).
_PORT_RETRIES = 2


@pytest.mark.parametrize("flavour", ["px4", "ardupilot"])
def test_presets_find_each_other_with_no_flags(flavour: str) -> None:
    for attempt in range(_PORT_RETRIES + 1):
        _wait_default_ports_free()
        with procs.Proc("sitl", [sys.executable, "-m", "sitl", "--flavour", flavour, "--scenario", "e2e_arc"]) as sitl, \
             procs.Proc("companion", [sys.executable, "-m", "companion", "--config", f"config/sitl-{flavour}.yaml"]) as comp:
            ok = procs.companion_ready(comp, 30.0)
            port_taken = not ok and any("Address already in use" in ln for ln in comp.stderr)
            if port_taken and attempt < _PORT_RETRIES:
                print(f"attempt {attempt + 1}: 14540 taken, held by {_udp_port_holders(14540)}; retrying")
                continue
            if not ok:
                print(sitl.tail(20), comp.tail(30), sep="\n")
                if port_taken:
                    print("14540 held by", _udp_port_holders(14540))
            assert ok, "no TIMESYNC + camera frames over the default ports"
            assert any(f"ap={flavour}" in ln for ln in comp.stderr)
            r = subprocess.run([sys.executable, "scripts/gcs", "status", "--duration", "3"], cwd=procs.ROOT,
                               capture_output=True, text=True, timeout=30)
            assert r.returncode == 0, r.stdout + r.stderr
            assert "heartbeat 1:191 companion ONBOARD_CONTROLLER" in r.stdout  # scripts/gcs names what it hears
            return
