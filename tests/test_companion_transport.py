"""Link URLs and the asyncio transports moving MAVLink over loopback."""

from __future__ import annotations

import asyncio
import os
import socket

import pytest

from companion.mavlink_codec import MavCodec, mavlink
from companion.transport import LinkUrl, MavEndpoint, parse_url


@pytest.mark.parametrize(
    "url, expected",
    [
        ("udpin://0.0.0.0:14540", LinkUrl("udpin", "0.0.0.0", 14540)),
        ("udp://:14540", LinkUrl("udpin", "0.0.0.0", 14540)),
        ("udpout://127.0.0.1:14550", LinkUrl("udpout", "127.0.0.1", 14550)),
        ("tcpout://localhost:5760", LinkUrl("tcpout", "localhost", 5760)),
        ("tcp://10.0.0.2:5760", LinkUrl("tcpout", "10.0.0.2", 5760)),
        ("tcpin://0.0.0.0:5760", LinkUrl("tcpin", "0.0.0.0", 5760)),
        ("serial:///dev/ttyAMA0:921600", LinkUrl("serial", device="/dev/ttyAMA0", baud=921600)),
        ("serial:///dev/ttyUSB0", LinkUrl("serial", device="/dev/ttyUSB0", baud=57600)),
    ],
)
def test_parse_good_urls(url: str, expected: LinkUrl) -> None:
    assert parse_url(url) == expected


@pytest.mark.parametrize(
    "url, fragment",
    [
        ("14540", "expected a link URL"),
        ("quic://1.2.3.4:5", "unknown link scheme"),
        ("udpin://0.0.0.0", "missing :port"),
        ("udpout://127.0.0.1:99999", "bad port"),
        ("udpout://127.0.0.1:0", "port 0"),
        ("udpout://:14550", "missing host"),
        ("serial://dev/ttyAMA0:921600", "absolute device path"),
        ("serial:///dev/ttyAMA0:fast", "bad baud"),
        ("serial:///dev/ttyAMA0:12345", "unsupported baud"),
    ],
)
def test_parse_bad_urls_say_what_is_wrong(url: str, fragment: str) -> None:
    with pytest.raises(ValueError, match=fragment):
        parse_url(url)


def _hb() -> object:
    return mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, 0, 0, 3, 3)


def test_udpin_answers_the_latest_sender_and_survives_garbage() -> None:
    async def run() -> None:
        got: list[str] = []
        ep = MavEndpoint("ap", "udpin://127.0.0.1:0", MavCodec(1, 191), lambda m, t: got.append(m.get_type()))
        await ep.open()
        port = ep.transport.local_port
        assert port and ep.send(_hb()) is False  # nobody talked to us yet: dropped, counted
        assert ep.transport.dropped_sends == 1
        peer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        peer.bind(("127.0.0.1", 0))
        peer.setblocking(False)
        ap = MavCodec(1, 1)
        peer.sendto(os.urandom(300), ("127.0.0.1", port))  # garbage datagram
        good = ap.encode(_hb())
        peer.sendto(good[:7], ("127.0.0.1", port))  # truncated frame must not eat the next datagram
        peer.sendto(good, ("127.0.0.1", port))
        for _ in range(50):
            await asyncio.sleep(0.01)
            if "HEARTBEAT" in got:
                break
        # pymavlink cannot CRC-check ids it does not know: random bytes occasionally parse as UNKNOWN_nn
        assert [g for g in got if not g.startswith("UNKNOWN_")] == ["HEARTBEAT"]
        assert ep.codec.stats.bad_data >= 1
        assert ep.send(_hb())
        await asyncio.sleep(0.05)
        data = peer.recv(1000)
        assert [m.get_type() for m in ap.decode_datagram(data)] == ["HEARTBEAT"]
        ep.close()
        peer.close()

    asyncio.run(asyncio.wait_for(run(), 5))


def test_tcp_client_and_server_carry_a_split_stream() -> None:
    async def run() -> None:
        got: list[str] = []
        server = MavEndpoint("srv", "tcpin://127.0.0.1:0", MavCodec(1, 1), lambda m, t: got.append(m.get_type()))
        await server.open()
        port = server.transport.local_port
        client_got: list[str] = []
        client = MavEndpoint("cli", f"tcpout://127.0.0.1:{port}", MavCodec(1, 191), lambda m, t: client_got.append(m.get_type()))
        await client.open()
        for _ in range(100):
            await asyncio.sleep(0.02)
            if client.transport.connected:
                break
        assert client.transport.connected
        for _ in range(3):
            client.send(_hb())
        server.send(mavlink.MAVLink_timesync_message(0, 5))
        for _ in range(100):
            await asyncio.sleep(0.02)
            if len(got) == 3 and client_got:
                break
        assert got == ["HEARTBEAT"] * 3 and client_got == ["TIMESYNC"]
        client.close()
        server.close()

    asyncio.run(asyncio.wait_for(run(), 10))


def test_serial_transport_over_a_pty() -> None:
    import pty

    async def run() -> None:
        master, slave = pty.openpty()
        name = os.ttyname(slave)
        got: list[str] = []
        ep = MavEndpoint("ser", f"serial://{name}:921600", MavCodec(1, 191), lambda m, t: got.append(m.get_type()))
        await ep.open()
        os.write(master, MavCodec(1, 1).encode(_hb()))
        for _ in range(100):
            await asyncio.sleep(0.01)
            if got:
                break
        assert got == ["HEARTBEAT"]
        assert ep.send(mavlink.MAVLink_timesync_message(0, 7))
        await asyncio.sleep(0.05)
        data = os.read(master, 1000)
        assert [m.get_type() for m in MavCodec(1, 1).decode_stream(data)] == ["TIMESYNC"]
        ep.close()
        os.close(master)
        os.close(slave)

    asyncio.run(asyncio.wait_for(run(), 5))


def test_missing_serial_device_is_a_clear_error() -> None:
    async def run() -> None:
        ep = MavEndpoint("ser", "serial:///dev/does-not-exist:57600", MavCodec(1, 191), lambda m, t: None)
        with pytest.raises(OSError, match="/dev/does-not-exist"):
            await ep.open()

    asyncio.run(run())


def test_udpin_reply_address_is_not_stolen_by_garbage_or_strangers() -> None:
    async def run() -> None:
        ep = MavEndpoint("ap", "udpin://127.0.0.1:0", MavCodec(1, 191), lambda m, t: None,
                         peer_filter=lambda m: m.get_srcSystem() == 1)
        await ep.open()
        port = ep.transport.local_port
        ap = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        ap.bind(("127.0.0.1", 0))
        bad = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        bad.bind(("127.0.0.1", 0))
        ap.sendto(MavCodec(1, 1).encode(_hb()), ("127.0.0.1", port))
        await asyncio.sleep(0.05)
        assert ep.transport.peer == ap.getsockname()
        bad.sendto(os.urandom(100), ("127.0.0.1", port))  # garbage
        bad.sendto(MavCodec(7, 1).encode(_hb()), ("127.0.0.1", port))  # a valid stranger
        await asyncio.sleep(0.05)
        assert ep.transport.peer == ap.getsockname()
        ep.close()
        ap.close()
        bad.close()

    asyncio.run(asyncio.wait_for(run(), 5))


def test_serial_device_gone_stops_reading_and_reopens() -> None:
    import pty

    async def run() -> None:
        master, slave = pty.openpty()
        name = os.ttyname(slave)
        got: list[str] = []
        ep = MavEndpoint("ser", f"serial://{name}:115200", MavCodec(1, 191), lambda m, t: got.append(m.get_type()))
        await ep.open()
        os.close(master)  # the far end vanishes: reads now fail with EIO
        await asyncio.sleep(0.3)
        tr = ep.transport
        assert tr.reopens >= 1 and not tr.connected  # not spinning on a dead fd
        ep.close()
        os.close(slave)

    asyncio.run(asyncio.wait_for(run(), 5))
