"""sd_notify on a fake NOTIFY_SOCKET (issue 5, Operations: systemd)."""

import os
import socket
import uuid

import pytest

from companion.sdnotify import Notifier, WatchdogFeeder, watchdog_interval_s


def _recv_all(sock):
    out = []
    sock.settimeout(0.2)
    while True:
        try:
            out.append(sock.recv(4096).decode())
        except (socket.timeout, BlockingIOError):
            return out


@pytest.fixture
def fake_systemd(tmp_path):
    path = str(tmp_path / "notify.sock")
    s = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    s.bind(path)
    try:
        yield path, s
    finally:
        s.close()


def test_ready_status_watchdog_stopping_reach_the_socket(fake_systemd):
    path, sock = fake_systemd
    n = Notifier(env={"NOTIFY_SOCKET": path})
    assert n.enabled
    assert n.ready("links up")
    assert n.status("TRACKING h=3.2 m")
    assert n.watchdog()
    assert n.stopping()
    assert _recv_all(sock) == ["READY=1\nSTATUS=links up", "STATUS=TRACKING h=3.2 m", "WATCHDOG=1", "STOPPING=1"]


def test_abstract_socket_name(fake_systemd):
    name = f"precland-test-{uuid.uuid4().hex}"
    s = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    s.bind(b"\0" + name.encode())
    try:
        n = Notifier(env={"NOTIFY_SOCKET": "@" + name})
        assert n.ready()
        assert _recv_all(s) == ["READY=1"]
    finally:
        s.close()


def test_no_socket_is_a_silent_noop_and_newlines_cannot_inject_keys(fake_systemd, tmp_path):
    n = Notifier(env={})
    assert not n.enabled and not n.ready() and not n.watchdog()
    path, sock = fake_systemd
    n = Notifier(env={"NOTIFY_SOCKET": path})
    n.status("bad\nWATCHDOG=1")
    assert _recv_all(sock) == ["STATUS=bad WATCHDOG=1"]
    # a vanished socket is counted, not raised
    gone = Notifier(env={"NOTIFY_SOCKET": str(tmp_path / "missing.sock")})
    assert gone.ready() is False and gone.errors == 1
    assert Notifier(env={"NOTIFY_SOCKET": "relative/path"}).enabled is False


def test_watchdog_usec_parsing():
    assert watchdog_interval_s({}) is None
    assert watchdog_interval_s({"WATCHDOG_USEC": "5000000"}) == 5.0
    assert watchdog_interval_s({"WATCHDOG_USEC": "garbage"}) is None
    assert watchdog_interval_s({"WATCHDOG_USEC": "0"}) is None
    assert watchdog_interval_s({"WATCHDOG_USEC": "2000000", "WATCHDOG_PID": str(os.getpid())}) == 2.0
    assert watchdog_interval_s({"WATCHDOG_USEC": "2000000", "WATCHDOG_PID": "1"}) is None


def test_feeder_pings_at_half_interval_only_while_healthy(fake_systemd):
    path, sock = fake_systemd
    env = {"NOTIFY_SOCKET": path, "WATCHDOG_USEC": "1000000"}
    feeder = WatchdogFeeder.from_env(Notifier(env=env), env)
    assert feeder.enabled and feeder.interval_s == 1.0
    sent = []
    # a healthy 50 Hz loop for 2 s: a ping every 0.5 s -> 4 pings (t = 0, 0.5, 1.0, 1.5)
    for i in range(100):
        t = i * 0.02
        if feeder.feed(t, healthy=True):
            sent.append(round(t, 2))
    assert sent == [0.0, 0.5, 1.0, 1.5]
    # the loop turns unhealthy (stale inputs) for 2 s: not one ping, systemd would restart us
    for i in range(100, 200):
        assert not feeder.feed(i * 0.02, healthy=False)
    assert feeder.withheld == 100
    # recovers: pings resume at once
    assert feeder.feed(4.0, healthy=True)
    assert _recv_all(sock) == ["WATCHDOG=1"] * 5


def test_feeder_disabled_without_watchdogsec(fake_systemd):
    path, sock = fake_systemd
    feeder = WatchdogFeeder.from_env(Notifier(env={"NOTIFY_SOCKET": path}), {"NOTIFY_SOCKET": path})
    assert not feeder.enabled and not feeder.feed(0.0, True)
    assert _recv_all(sock) == []
