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


def test_mode_change_marks_and_the_daemons_control_messages_after_it_are_counted():
    """The hand-over cases' judge: after the autopilot's heartbeat shows a new mode, every
    SET_ATTITUDE_TARGET / DO_SET_MODE the daemon still sends (beyond the grace) is counted."""
    sitl, daemon, px, to_proxy = _world(LinkFault())
    ap, comp = MavCodec(1, 1), MavCodec(1, 191)
    hb = lambda mode: ap.encode(mavlink.MAVLink_heartbeat_message(2, 12, 0x81, mode, 4, 3))  # noqa: E731
    sp = comp.encode(mavlink.MAVLink_set_attitude_target_message(0, 1, 1, 7, [1, 0, 0, 0], 0, 0, 0, 0.5))
    mode_req = comp.encode(mavlink.MAVLink_command_long_message(1, 1, 176, 0, 1, 4, 3, 0, 0, 0, 0))
    try:
        px.mark_grace_s = 0.0
        sitl.sendto(hb(393216), to_proxy)  # OFFBOARD before the trigger
        _drain(daemon)
        px.arm()
        px.trigger()
        daemon.sendto(sp, px.b.getsockname())  # not counted: the mode has not changed
        _drain(sitl)
        assert px.stats.setpoints_after == 0
        sitl.sendto(hb(393216), to_proxy)
        _drain(daemon)
        assert px.stats.mode_changed_to is None
        sitl.sendto(hb(50593792), to_proxy)  # AUTO.LOITER: the pilot took over
        _drain(daemon)
        assert px.stats.mode_changed_to == 50593792 and px.t_mark is not None
        for data in (sp, sp, mode_req):
            daemon.sendto(data, px.b.getsockname())
        _drain(sitl)
        assert px.stats.setpoints_after == 2 and px.stats.mode_requests_after == 1
    finally:
        px.stop()
        sitl.close()
        daemon.close()


def test_injected_commands_come_from_the_given_system_at_the_given_count():
    sitl, daemon, px, to_proxy = _world(LinkFault(inject=((77, 31011, 20, 200.0),)))
    try:
        px.arm()
        px.trigger()
        daemon.settimeout(0.5)
        got = []
        t_end = time.monotonic() + 3.0
        while len(got) < 20 and time.monotonic() < t_end:
            got += _drain(daemon)
        msgs = [m for g in got for m in MavCodec(1, 191).decode_datagram(g)]
        assert len(msgs) == 20 and px.stats.injected == 20
        assert {(m.get_srcSystem(), m.get_type(), m.command, m.target_component) for m in msgs} == {(77, "COMMAND_LONG", 31011, 191)}
    finally:
        px.stop()
        sitl.close()
        daemon.close()


def test_raw_injection_then_the_captured_gcs_command_replayed_byte_for_byte():
    """inject_raw goes out as given at the trigger, then each GCS command datagram forwarded before the
    trigger (signature and all) is sent again inject_captured times; later ones are not captured."""
    sitl, daemon, px, to_proxy = _world(LinkFault(inject_raw=(b"raw-1", b"raw-2"), inject_captured=3, inject_raw_hz=200.0))
    try:
        gcs = MavCodec(255, 190, signing_key=bytes(range(32)))
        land = gcs.encode(mavlink.MAVLink_command_long_message(1, 191, 21, 0, 0, 2, 0, 0, 0, 0, 0))
        sitl.sendto(land, to_proxy)  # the router forwarding the GCS's land
        sitl.sendto(_hb(MavCodec(1, 1)), to_proxy)  # not a GCS command: not captured
        assert _drain(daemon) == [land, _hb(MavCodec(1, 1))]
        px.arm()
        px.trigger()
        sitl.sendto(gcs.encode(mavlink.MAVLink_command_long_message(1, 191, 21, 0, 0, 2, 0, 0, 0, 0, 0)), to_proxy)
        got = []
        t_end = time.monotonic() + 3.0
        while len(got) < 6 and time.monotonic() < t_end:
            got += _drain(daemon)
        assert [g for g in got if g.startswith(b"raw")] == [b"raw-1", b"raw-2"]
        assert got.count(land) == 3 and px.stats.captured == 1 and px.stats.replayed == 3 and px.stats.injected_raw == 2
    finally:
        px.stop()
        sitl.close()
        daemon.close()


def test_signing_case_commands_are_what_their_names_say(tmp_path):
    """faults.py's signing case: unsigned / another key / recorded with the key, as a keyed codec sees them."""
    import faults

    sign = faults._signing_setup(tmp_path, "px4")
    from companion.signing import load_key

    key = load_key(sign.key_path)
    bad = faults._signing_bad(31011, 2)
    judge = MavCodec(1, 191, signing_key=key)
    assert [judge.refusal_kind(b) for b in bad] == ["unsigned", "unsigned", "bad_signature", "bad_signature"]
    assert "signing_key: " + str(sign.key_path) in sign.config.read_text()
    # the recordings verify with the key; once the GCS's stream has moved on they are replays
    fresh = MavCodec(255, 190, signing_key=key).encode(mavlink.MAVLink_command_long_message(1, 191, 21, 0, 0, 2, 0, 0, 0, 0, 0))
    assert len(judge.decode_datagram(fresh)) == 1
    assert all(judge.decode_datagram(r) == [] for r in sign.recorded)
    assert judge.stats.refused == {"replayed": len(sign.recorded)}


def test_fuzz_reaches_every_port_it_is_given_with_its_count():
    # (100 each: both sockets must hold what arrives while the other is drained)
    gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gcs.bind(("127.0.0.1", 0))
    gcs.settimeout(0.3)
    sitl, daemon, px, _ = _world(LinkFault(fuzz_n=100, fuzz_rate_hz=1000.0, fuzz_extra=(("gcs", gcs.getsockname()[1]),)))
    try:
        px.arm()
        got = {"autopilot": [], "gcs": []}
        t_end = time.monotonic() + 5.0
        while (len(got["autopilot"]) < 100 or len(got["gcs"]) < 100) and time.monotonic() < t_end:
            got["autopilot"] += _drain(daemon)
            got["gcs"] += _drain(gcs)
        time.sleep(0.3)
        assert len(got["autopilot"]) == 100 and len(got["gcs"]) == 100
        assert px.stats.fuzzed_to == {"autopilot": 100, "gcs": 100} and px.stats.fuzzed == 200
        assert got["autopilot"] != got["gcs"]  # each port its own random stream
    finally:
        px.stop()
        sitl.close()
        daemon.close()
        gcs.close()
