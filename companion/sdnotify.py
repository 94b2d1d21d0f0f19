"""systemd's sd_notify protocol without a dependency.

systemd (``Type=notify``) passes ``$NOTIFY_SOCKET``: a path, or an abstract
socket name starting with ``@``.  We send newline-separated ``KEY=VALUE``
datagrams to it over ``AF_UNIX`` / ``SOCK_DGRAM`` (sd_notify(3)):

- ``READY=1`` once the links are up (systemd then counts the unit started);
- ``STATUS=...`` a one-line human status shown by ``systemctl status``;
- ``WATCHDOG=1`` a keep-alive; with ``WatchdogSec=`` set, systemd kills and
  restarts the service if none arrives within ``$WATCHDOG_USEC``;
- ``STOPPING=1`` at clean shutdown.

Without ``$NOTIFY_SOCKET`` (run by hand, in tests) every call is a no-op that
returns False, so the daemon needs no special case.  Send errors are counted,
never raised: a broken notify socket must not take down a flight.

The watchdog is the interesting part.  :class:`WatchdogFeeder` is fed by the
daemon's control loop each period with "am I healthy?"; it pings systemd at
half the watchdog interval *only* while the loop reports healthy and has
reported recently.  A hung or sick loop therefore stops the pings and systemd
restarts the daemon, which is the point of a watchdog: a timer thread that
pinged unconditionally would keep a dead loop alive.
"""

from __future__ import annotations

import os
import socket
from dataclasses import dataclass
from typing import Mapping


def _address(notify_socket: str) -> str | bytes:
    # "@name" is Linux's abstract namespace: the kernel wants a leading NUL byte.
    if notify_socket.startswith("@"):
        return b"\0" + notify_socket[1:].encode()
    return notify_socket


def watchdog_interval_s(env: Mapping[str, str] | None = None) -> float | None:
    """systemd's watchdog timeout in seconds from ``$WATCHDOG_USEC``, or None if off.

    ``$WATCHDOG_PID``, when set, names the process meant to feed the watchdog;
    another process (a child that inherited the environment) must not.
    """
    env = os.environ if env is None else env
    raw = env.get("WATCHDOG_USEC")
    if not raw:
        return None
    try:
        usec = int(raw)
    except ValueError:
        return None
    if usec <= 0:
        return None
    pid = env.get("WATCHDOG_PID")
    if pid:
        try:
            if int(pid) != os.getpid():
                return None
        except ValueError:
            return None
    return usec / 1e6


class Notifier:
    """Sends sd_notify datagrams to ``$NOTIFY_SOCKET`` (or the socket given)."""

    def __init__(self, notify_socket: str | None = None, env: Mapping[str, str] | None = None) -> None:
        env = os.environ if env is None else env
        self.address = notify_socket if notify_socket is not None else env.get("NOTIFY_SOCKET") or None
        self.errors = 0
        self.sent = 0
        self._sock: socket.socket | None = None
        if self.address:
            if not (self.address.startswith("/") or self.address.startswith("@")):
                # systemd only ever hands out absolute paths or abstract names
                self.errors += 1
                self.address = None
            else:
                self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC)
                self._sock.setblocking(False)

    @property
    def enabled(self) -> bool:
        return self._sock is not None

    def notify(self, **fields: str | int) -> bool:
        """Send ``KEY=VALUE`` lines (``notify(READY=1, STATUS="up")``); True if sent."""
        if self._sock is None or self.address is None:
            return False
        lines = []
        for k, v in fields.items():
            text = str(v).replace("\n", " ")  # one field per line; a newline would start a new key
            lines.append(f"{k}={text}")
        try:
            self._sock.sendto("\n".join(lines).encode("utf-8", "replace"), _address(self.address))
        except OSError:
            self.errors += 1
            return False
        self.sent += 1
        return True

    def ready(self, status: str | None = None) -> bool:
        return self.notify(READY=1, **({"STATUS": status} if status else {}))

    def status(self, text: str) -> bool:
        return self.notify(STATUS=text)

    def watchdog(self) -> bool:
        return self.notify(WATCHDOG=1)

    def stopping(self, status: str | None = None) -> bool:
        return self.notify(STOPPING=1, **({"STATUS": status} if status else {}))

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None


@dataclass
class WatchdogFeeder:
    """Pings the systemd watchdog only while the control loop says it is healthy.

    Sans-IO about time: the daemon calls :meth:`feed` from its control loop
    each period with its monotonic time and its health verdict (inputs fresh,
    loop on time).  A ping goes out at most every ``interval_s / 2`` and only
    if the loop is healthy *now*; an unhealthy verdict (or no call at all,
    which is what a hung loop looks like) lets the watchdog expire.
    ``interval_s`` None (no ``WatchdogSec``) disables it.
    """

    notifier: Notifier
    interval_s: float | None
    last_ping_s: float | None = None
    pings: int = 0
    withheld: int = 0

    @classmethod
    def from_env(cls, notifier: Notifier, env: Mapping[str, str] | None = None) -> "WatchdogFeeder":
        return cls(notifier, watchdog_interval_s(env))

    @property
    def enabled(self) -> bool:
        return self.interval_s is not None and self.notifier.enabled

    def feed(self, t_s: float, healthy: bool) -> bool:
        """Call once per control period; returns True when a WATCHDOG=1 was sent."""
        if not self.enabled:
            return False
        if not healthy:
            self.withheld += 1
            return False
        assert self.interval_s is not None
        if self.last_ping_s is not None and t_s - self.last_ping_s < self.interval_s / 2:
            return False
        if self.notifier.watchdog():
            self.last_ping_s = t_s
            self.pings += 1
            return True
        return False
