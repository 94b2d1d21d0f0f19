"""scripts/fault_proxy.py: the UDP proxy of the fault matrix does what each fault says, no more."""

import socket
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
from fault_proxy import HEARTBEAT_ID, LinkFault, UdpFaultProxy, mav2_ids  # noqa: E402

from companion import procs  # noqa: E402
from companion.mavlink_codec import MavCodec, mavlink  # noqa: E402


def _world(fault: LinkFault, seed: int = 0):
    sitl = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sitl.bind(("127.0.0.1", 0))
    daemon = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    daemon.bind(("127.0.0.1", 0))
    listen = procs.free_port()
    px = UdpFaultProxy(listen, sitl.getsockname()[1], daemon.getsockname()[1], fault, np.random.default_rng(seed)).start()
    for s in (sitl, daemon):
        s.settimeout(0.3)
    return sitl, daemon, px, ("127.0.0.1", listen)


def _drain(sock: socket.socket) -> list[bytes]:
    out = []
    try:
        while True:
            out.append(sock.recvfrom(65535)[0])
    except socket.timeout:
        return out


def _hb(seq_codec: MavCodec) -> bytes:
    return seq_codec.encode(mavlink.MAVLink_heartbeat_message(2, 12, 0, 0, 0, 3))


def test_loss_duplication_and_order_of_an_armed_proxy():
    sitl, daemon, px, to_proxy = _world(LinkFault(loss=0.3, dup=0.2))
    try:
        for k in range(200):  # before arm(): everything passes, in order
            sitl.sendto(k.to_bytes(2, "big"), to_proxy)
        got = _drain(daemon)
        assert [int.from_bytes(g, "big") for g in got] == list(range(200))
        px.arm()
        daemon.settimeout(0.05)
        got = []
        for k in range(2000):
            sitl.sendto(k.to_bytes(2, "big"), to_proxy)
            if k % 50 == 49:  # drained in batches: a socket buffer overflow is not the proxy's loss
                got += _drain(daemon)
        got += _drain(daemon)
        lost = px.stats.lost
        assert 0.25 < lost / 2000 < 0.35  # 30 % +- noise of a seeded draw
        assert len(got) == 2000 - lost + px.stats.duplicated and px.stats.duplicated > 100
    finally:
        px.stop()


def test_burst_is_total_loss_both_ways_for_its_length_only():
    sitl, daemon, px, to_proxy = _world(LinkFault(burst_s=0.3))
    try:
        px.trigger()
        sitl.sendto(b"during", to_proxy)
        assert _drain(daemon) == []
        time.sleep(0.35)
        sitl.sendto(b"after", to_proxy)
        assert _drain(daemon) == [b"after"]
    finally:
        px.stop()


def test_heartbeat_stop_drops_only_the_heartbeat_of_that_system():
    sitl, daemon, px, to_proxy = _world(LinkFault(drop_msgid=HEARTBEAT_ID, drop_sysid=1, for_s=10.0))
    ap, target = MavCodec(1, 1), MavCodec(2, 1)
    try:
        px.trigger()
        att = ap.encode(mavlink.MAVLink_attitude_quaternion_message(1, 1, 0, 0, 0, 0, 0, 0))
        for data in (_hb(ap), att, _hb(target)):
            sitl.sendto(data, to_proxy)
        got = _drain(daemon)
        assert [mav2_ids(g)[0] for g in got] == [(1, mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION), (2, 0)]
    finally:
        px.stop()


def test_gps_glitch_is_a_valid_message_moved_north():
    sitl, daemon, px, to_proxy = _world(LinkFault(glitch_north_m=20.0, drop_sysid=2, for_s=10.0))
    target = MavCodec(2, 1)
    try:
        px.trigger()
        sitl.sendto(target.encode(mavlink.MAVLink_global_position_int_message(5, 473977418, 85455939, 0, 0, 0, 0, 0, 0)),
                    to_proxy)
        got = _drain(daemon)
        msgs = MavCodec(255, 0).decode_datagram(got[0])
        assert len(msgs) == 1 and msgs[0].get_srcSystem() == 2  # the CRC is right: it decodes
        assert abs((msgs[0].lat - 473977418) * 1e-7 * 111_320.0 - 20.0) < 0.05
    finally:
        px.stop()
