"""MAVLink byte transports for the asyncio daemon, named by MAVSDK-like URLs.

=============================  ==========================================================
``udpin://0.0.0.0:14540``      bind and listen; replies go to the latest sender (PX4 SITL
                               sends its offboard link to 14540).  ``udp://:14540`` (MAVSDK's
                               old spelling) means the same.
``udpout://127.0.0.1:14550``   send to a fixed address from an ephemeral port.
``tcpout://host:5760``         connect as a client (``tcp://`` is the same); reconnects.
``tcpin://0.0.0.0:5760``       listen; every connected client gets what we send.
``serial:///dev/ttyAMA0:921600``  raw serial via termios (no pyserial); ``serial:///dev/ttyUSB0``
                               defaults to 57600 baud.
=============================  ==========================================================

A transport only moves bytes.  :class:`MavEndpoint` puts one on top of the
codec (:mod:`companion.mavlink_codec`): UDP datagrams go through
``decode_datagram`` (parser reset at each datagram end), streams through
``decode_stream``.  Nothing here blocks the event loop; a send to a link that
is not up yet is dropped and counted, never queued without bound.
"""

from __future__ import annotations

import asyncio
import logging
import os
import time
from dataclasses import dataclass
from typing import Callable, Protocol

from .mavlink_codec import MavCodec, MAVLinkMessage

log = logging.getLogger("precland.transport")

_KINDS = ("udpin", "udpout", "tcpin", "tcpout", "serial")
_ALIASES = {"udp": "udpin", "tcp": "tcpout"}
_DEFAULT_BAUD = 57600


@dataclass(frozen=True)
class LinkUrl:
    kind: str  # one of _KINDS
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int = 0

    def __str__(self) -> str:
        if self.kind == "serial":
            return f"serial://{self.device}:{self.baud}"
        return f"{self.kind}://{self.host}:{self.port}"


def parse_url(url: str) -> LinkUrl:
    """Parse a link URL; ``ValueError`` with a message saying what is wrong."""
    if not isinstance(url, str) or "://" not in url:
        raise ValueError(f"expected a link URL like udpin://0.0.0.0:14540, got {url!r}")
    scheme, rest = url.split("://", 1)
    scheme = _ALIASES.get(scheme.lower(), scheme.lower())
    if scheme not in _KINDS:
        raise ValueError(f"unknown link scheme {scheme!r} in {url!r} (expected one of {', '.join(_KINDS)})")
    if scheme == "serial":
        if not rest.startswith("/"):
            raise ValueError(f"serial URL needs an absolute device path, e.g. serial:///dev/ttyAMA0:921600, got {url!r}")
        dev, baud = rest, _DEFAULT_BAUD
        if ":" in rest:
            dev, b = rest.rsplit(":", 1)
            if not b.isdigit() or int(b) <= 0:
                raise ValueError(f"bad baud rate {b!r} in {url!r}")
            baud = int(b)
        if baud not in _BAUDS:
            raise ValueError(f"unsupported baud rate {baud} in {url!r} (supported: {', '.join(map(str, sorted(_BAUDS)))})")
        return LinkUrl("serial", device=dev, baud=baud)
    host, sep, port_s = rest.rpartition(":")
    if not sep:
        raise ValueError(f"missing :port in {url!r}")
    host = host.strip("[]")
    if not host:
        host = "0.0.0.0" if scheme in ("udpin", "tcpin") else ""
    if not host:
        raise ValueError(f"missing host in {url!r}")
    if not port_s.isdigit() or not 0 <= int(port_s) <= 65535:
        raise ValueError(f"bad port {port_s!r} in {url!r} (expected 0-65535)")
    port = int(port_s)
    if port == 0 and scheme in ("udpout", "tcpout"):
        raise ValueError(f"port 0 is not a destination in {url!r}")
    return LinkUrl(scheme, host=host, port=port)


def _termios_bauds() -> dict[int, int]:
    try:
        import termios
    except ImportError:  # pragma: no cover - not on Linux
        return {}
    out = {}
    for b in (9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000, 576000, 921600, 1000000, 1500000, 2000000, 3000000):
        const = getattr(termios, f"B{b}", None)
        if const is not None:
            out[b] = const
    return out


_BAUDS = _termios_bauds()

# ----------------------------------------------------------------------------- transports

Receiver = Callable[[bytes, object], None]  # (data, peer address or None)


class Transport(Protocol):
    url: LinkUrl
    is_stream: bool
    dropped_sends: int

    async def open(self, on_bytes: Receiver) -> None: ...
    def send(self, data: bytes) -> bool: ...
    def close(self) -> None: ...
    @property
    def connected(self) -> bool: ...
    @property
    def local_port(self) -> int | None: ...


class _UdpProto(asyncio.DatagramProtocol):
    def __init__(self, owner: "UdpTransport") -> None:
        self.owner = owner

    def datagram_received(self, data: bytes, addr: object) -> None:
        self.owner._on_datagram(data, addr)

    def error_received(self, exc: Exception) -> None:  # ICMP port unreachable etc.: peer not up yet
        self.owner.send_errors += 1


class UdpTransport:
    """udpin (listen, answer the latest sender) or udpout (fixed destination)."""

    is_stream = False

    def __init__(self, url: LinkUrl) -> None:
        self.url = url
        self.peer: tuple[str, int] | None = (url.host, url.port) if url.kind == "udpout" else None
        self._tr: asyncio.DatagramTransport | None = None
        self._on_bytes: Receiver | None = None
        self.dropped_sends = 0
        self.send_errors = 0

    async def open(self, on_bytes: Receiver) -> None:
        self._on_bytes = on_bytes
        loop = asyncio.get_running_loop()
        if self.url.kind == "udpin":
            self._tr, _ = await loop.create_datagram_endpoint(
                lambda: _UdpProto(self), local_addr=(self.url.host, self.url.port)
            )
        else:
            self._tr, _ = await loop.create_datagram_endpoint(lambda: _UdpProto(self), family=2, local_addr=("0.0.0.0", 0))

    def _on_datagram(self, data: bytes, addr: object) -> None:
        if self._on_bytes is not None:
            self._on_bytes(data, addr)

    def adopt_peer(self, addr: object) -> None:
        """udpin: reply to ``addr`` from now on.  The endpoint calls this only for a datagram
        that carried a valid message from the peer it expects, so garbage (or a stranger)
        sending to our port cannot steal the replies."""
        if self.url.kind == "udpin" and addr is not None:
            self.peer = addr  # type: ignore[assignment]

    def send(self, data: bytes) -> bool:
        if self._tr is None or self.peer is None or self._tr.is_closing():
            self.dropped_sends += 1
            return False
        try:
            self._tr.sendto(data, self.peer)
        except OSError:
            self.send_errors += 1
            return False
        return True

    def close(self) -> None:
        if self._tr is not None:
            self._tr.close()

    @property
    def connected(self) -> bool:
        return self._tr is not None and self.peer is not None

    @property
    def local_port(self) -> int | None:
        if self._tr is None:
            return None
        return int(self._tr.get_extra_info("sockname")[1])


class _StreamProto(asyncio.Protocol):
    def __init__(self, on_data: Callable[[bytes, object], None], on_lost: Callable[["_StreamProto"], None]) -> None:
        self.on_data = on_data
        self.on_lost = on_lost
        self.transport: asyncio.Transport | None = None
        self.peer: object = None

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = transport  # type: ignore[assignment]
        self.peer = transport.get_extra_info("peername")

    def data_received(self, data: bytes) -> None:
        self.on_data(data, self.peer)

    def connection_lost(self, exc: Exception | None) -> None:
        self.on_lost(self)


class TcpTransport:
    """tcpout (client, reconnecting every second) or tcpin (server, many clients)."""

    is_stream = True
    # Writes beyond this are dropped: a stalled peer must not grow our memory.
    MAX_BUFFERED = 256 * 1024

    def __init__(self, url: LinkUrl) -> None:
        self.url = url
        self._conns: list[_StreamProto] = []
        self._server: asyncio.AbstractServer | None = None
        self._task: asyncio.Task[None] | None = None
        self._on_bytes: Receiver | None = None
        self._closing = False
        self.dropped_sends = 0

    async def open(self, on_bytes: Receiver) -> None:
        self._on_bytes = on_bytes
        loop = asyncio.get_running_loop()
        if self.url.kind == "tcpin":
            self._server = await loop.create_server(self._new_proto, self.url.host, self.url.port)
        else:
            self._task = asyncio.ensure_future(self._connect_loop())

    def _new_proto(self) -> _StreamProto:
        p = _StreamProto(self._data, self._lost)
        self._conns.append(p)
        return p

    def _data(self, data: bytes, peer: object) -> None:
        if self._on_bytes is not None:
            self._on_bytes(data, peer)

    def _lost(self, p: _StreamProto) -> None:
        if p in self._conns:
            self._conns.remove(p)

    async def _connect_loop(self) -> None:
        loop = asyncio.get_running_loop()
        while not self._closing:
            if not self._conns:
                try:
                    await loop.create_connection(self._new_proto, self.url.host, self.url.port)
                except OSError as err:
                    log.debug("tcpout %s: %s", self.url, err)
            await asyncio.sleep(1.0)

    def send(self, data: bytes) -> bool:
        sent = False
        for p in list(self._conns):
            tr = p.transport
            if tr is None or tr.is_closing():
                continue
            if tr.get_write_buffer_size() > self.MAX_BUFFERED:
                continue
            tr.write(data)
            sent = True
        if not sent:
            self.dropped_sends += 1
        return sent

    def close(self) -> None:
        self._closing = True
        if self._task is not None:
            self._task.cancel()
        if self._server is not None:
            self._server.close()
        for p in list(self._conns):
            if p.transport is not None:
                p.transport.close()

    @property
    def connected(self) -> bool:
        return bool(self._conns)

    @property
    def local_port(self) -> int | None:
        if self._server is not None and self._server.sockets:
            return int(self._server.sockets[0].getsockname()[1])
        return None


class SerialTransport:
    """A raw serial port through termios and the loop's reader (no pyserial)."""

    is_stream = True

    def __init__(self, url: LinkUrl) -> None:
        self.url = url
        self._fd: int | None = None
        self._on_bytes: Receiver | None = None
        self.dropped_sends = 0
        self.reopens = 0
        self._closed_by_user = False
        self._reopen_task: asyncio.Task[None] | None = None

    async def open(self, on_bytes: Receiver) -> None:
        import termios

        self._on_bytes = on_bytes
        try:
            fd = os.open(self.url.device, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        except OSError as err:
            raise OSError(err.errno, f"cannot open serial device {self.url.device}: {err.strerror}") from None
        try:
            attrs = termios.tcgetattr(fd)
            # cfmakeraw: no echo, no line editing, no CR/LF translation, 8N1.
            attrs[0] &= ~(termios.IGNBRK | termios.BRKINT | termios.PARMRK | termios.ISTRIP | termios.INLCR
                          | termios.IGNCR | termios.ICRNL | termios.IXON | termios.IXOFF)
            attrs[1] &= ~termios.OPOST
            attrs[2] &= ~(termios.CSIZE | termios.PARENB | termios.CSTOPB | getattr(termios, "CRTSCTS", 0))
            attrs[2] |= termios.CS8 | termios.CREAD | termios.CLOCAL
            attrs[3] &= ~(termios.ECHO | termios.ECHONL | termios.ICANON | termios.ISIG | termios.IEXTEN)
            attrs[4] = attrs[5] = _BAUDS[self.url.baud]
            attrs[6][termios.VMIN] = 0
            attrs[6][termios.VTIME] = 0
            termios.tcsetattr(fd, termios.TCSANOW, attrs)
        except termios.error:
            pass  # a pty or a pipe in tests: raw mode is not needed to move bytes
        self._fd = fd
        asyncio.get_running_loop().add_reader(fd, self._readable)

    def _readable(self) -> None:
        if self._fd is None:
            return
        try:
            data = os.read(self._fd, 4096)
        except (BlockingIOError, InterruptedError):
            return
        except OSError as err:
            # Unplugged USB adapter, EIO: stop reading (a dead fd is always "readable" and would
            # spin the loop) and try to reopen every second.
            log.warning("serial %s read error: %s; reopening", self.url.device, err)
            self._drop_and_reopen()
            return
        if not data:  # EOF on a tty: the device went away
            self._drop_and_reopen()
            return
        if self._on_bytes is not None:
            self._on_bytes(data, self.url.device)

    def _drop_and_reopen(self) -> None:
        self.close()
        self.reopens += 1
        loop = asyncio.get_running_loop()

        async def again() -> None:
            while self._fd is None and not self._closed_by_user:
                await asyncio.sleep(1.0)
                try:
                    await self.open(self._on_bytes)  # type: ignore[arg-type]
                    log.info("serial %s reopened", self.url.device)
                except OSError:
                    continue

        self._reopen_task = loop.create_task(again())

    def send(self, data: bytes) -> bool:
        if self._fd is None:
            self.dropped_sends += 1
            return False
        try:
            n = os.write(self._fd, data)
        except (BlockingIOError, InterruptedError):
            self.dropped_sends += 1  # the UART is full: drop rather than block the loop
            return False
        except OSError:
            self.dropped_sends += 1
            return False
        return n == len(data)

    def close(self) -> None:
        if self._fd is not None:
            try:
                asyncio.get_running_loop().remove_reader(self._fd)
            except RuntimeError:
                pass
            try:
                os.close(self._fd)
            except OSError:
                pass
            self._fd = None

    def shutdown(self) -> None:
        self._closed_by_user = True
        if self._reopen_task is not None:
            self._reopen_task.cancel()
        self.close()

    @property
    def connected(self) -> bool:
        return self._fd is not None

    @property
    def local_port(self) -> int | None:
        return None


def make_transport(url: str | LinkUrl) -> UdpTransport | TcpTransport | SerialTransport:
    u = parse_url(url) if isinstance(url, str) else url
    if u.kind in ("udpin", "udpout"):
        return UdpTransport(u)
    if u.kind in ("tcpin", "tcpout"):
        return TcpTransport(u)
    return SerialTransport(u)


# ----------------------------------------------------------------------------- endpoint

MessageHandler = Callable[[MAVLinkMessage, float], None]
RawTap = Callable[[str, bytes, float], None]  # ("in"|"out", raw frame bytes, t_monotonic_s)


class MavEndpoint:
    """One MAVLink link: transport + codec.  Messages go to ``on_message(msg, t_rx_s)``.

    ``tap`` (optional) sees every raw frame in and out, for the flight record.
    Received times are ``clock()`` at arrival (the companion monotonic clock).
    """

    def __init__(
        self,
        name: str,
        url: str | LinkUrl,
        codec: MavCodec,
        on_message: MessageHandler,
        *,
        tap: RawTap | None = None,
        clock: Callable[[], float] = time.monotonic,
        peer_filter: Callable[[MAVLinkMessage], bool] | None = None,
    ) -> None:
        """``peer_filter(msg)``: on udpin, a datagram with a message passing it makes its sender
        the reply address (default: any valid message)."""
        self.name = name
        self.peer_filter = peer_filter
        self.transport = make_transport(url)
        self.codec = codec
        self.on_message = on_message
        self.tap = tap
        self.clock = clock
        self.sent = 0
        self.received = 0
        self.handler_errors = 0

    async def open(self) -> None:
        await self.transport.open(self._on_bytes)

    def _on_bytes(self, data: bytes, peer: object) -> None:
        t = self.clock()
        if self.transport.is_stream:
            msgs = self.codec.decode_stream(data)
        else:
            msgs = self.codec.decode_datagram(data)
            if msgs and isinstance(self.transport, UdpTransport):
                if self.peer_filter is None or any(self.peer_filter(m) for m in msgs):
                    self.transport.adopt_peer(peer)
        for m in msgs:
            self.received += 1
            if self.tap is not None:
                try:
                    self.tap("in", bytes(m.get_msgbuf()), t)
                except Exception:  # noqa: BLE001 - recording must never stop flying
                    log.exception("flight record tap failed")
            try:
                self.on_message(m, t)
            except Exception:  # noqa: BLE001 - one bad message must not kill the link
                self.handler_errors += 1
                log.exception("%s: handler failed on %s", self.name, m.get_type())

    def send(self, msg: MAVLinkMessage) -> bool:
        data = self.codec.encode(msg)
        ok = self.transport.send(data)
        if ok:
            self.sent += 1
        if self.tap is not None:
            try:
                self.tap("out", data, self.clock())
            except Exception:  # noqa: BLE001
                log.exception("flight record tap failed")
        return ok

    def close(self) -> None:
        getattr(self.transport, "shutdown", self.transport.close)()
