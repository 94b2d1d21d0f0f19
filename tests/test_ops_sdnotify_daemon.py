"""The real daemon process speaks sd_notify to a fake systemd: READY, STATUS, WATCHDOG, STOPPING."""

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    p = s.getsockname()[1]
    s.close()
    return p


def _collect(sock, until, timeout_s):
    """Notify datagrams until ``until(msgs)`` or the timeout."""
    msgs = []
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end and not until(msgs):
        sock.settimeout(max(0.01, t_end - time.monotonic()))
        try:
            msgs.append((time.monotonic(), sock.recv(4096).decode()))
        except socket.timeout:
            break
    return msgs


def test_daemon_ready_status_watchdog_and_stopping(tmp_path):
    path = str(tmp_path / "notify.sock")
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(path)
    env = dict(os.environ, NOTIFY_SOCKET=path, WATCHDOG_USEC="1000000")
    env.pop("WATCHDOG_PID", None)
    cmd = [sys.executable, "-m", "companion", "--config", str(REPO / "config" / "sitl-px4.yaml"),
           "--autopilot-url", f"udpin://127.0.0.1:{_free_udp_port()}", "--camera", "none"]
    proc = subprocess.Popen(cmd, cwd=REPO, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        msgs = _collect(sock, lambda m: any("READY=1" in x for _, x in m), 30)
        assert any("READY=1" in x for _, x in msgs), (msgs, proc.poll())
        t_ready = next(t for t, x in msgs if "READY=1" in x)
        t_window = time.monotonic()
        more = _collect(sock, lambda m: False, 3.0)  # 3 s of what the idle daemon says
        window = time.monotonic() - t_window
        pings = [t for t, x in more if x == "WATCHDOG=1"]
        # fed at ~WatchdogSec / 2 = 0.5 s by the healthy (idle) control loop: ~6 in 3 s, never at 50 Hz.
        # (receive times are not used: on a loaded machine this process may read them in bursts)
        assert 2 <= len(pings) <= 2 * window / 0.5 + 1, (len(pings), window)
        assert any(x.startswith("STATUS=") for _, x in msgs + more)
        proc.send_signal(signal.SIGTERM)
        tail = _collect(sock, lambda m: any("STOPPING=1" in x for _, x in m), 10)
        assert any("STOPPING=1" in x for _, x in tail)
        assert proc.wait(timeout=10) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
        sock.close()
