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


@pytest.mark.parametrize("flavour", ["px4", "ardupilot"])
def test_presets_find_each_other_with_no_flags(flavour: str) -> None:
    _wait_default_ports_free()
    with procs.Proc("sitl", [sys.executable, "-m", "sitl", "--flavour", flavour, "--scenario", "e2e_arc"]) as sitl, \
         procs.Proc("companion", [sys.executable, "-m", "companion", "--config", f"config/sitl-{flavour}.yaml"]) as comp:
        ok = procs.companion_ready(comp, 30.0)
        if not ok:
            print(sitl.tail(20), comp.tail(30), sep="\n")
        assert ok, "no TIMESYNC + camera frames over the default ports"
        assert any(f"ap={flavour}" in ln for ln in comp.stderr)
        r = subprocess.run([sys.executable, "scripts/gcs", "status", "--duration", "3"], cwd=procs.ROOT,
                           capture_output=True, text=True, timeout=30)
        assert r.returncode == 0, r.stdout + r.stderr
        assert "comp 191: ONBOARD_CONTROLLER" in r.stdout
