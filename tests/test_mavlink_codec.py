"""The shared MAVLink 2 codec: round trips, garbage, truncation, signing."""

import numpy as np

from companion.mavlink_codec import MavCodec, mavlink


def _heartbeat():
    return mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, 0, 0, mavlink.MAV_STATE_STANDBY, 3
    )


def test_round_trip_is_mavlink2():
    tx, rx = MavCodec(1, 1), MavCodec(255, 190)
    data = tx.encode(_heartbeat())
    assert data[0] == 0xFD  # MAVLink 2 magic
    msgs = rx.decode_datagram(data)
    assert [m.get_type() for m in msgs] == ["HEARTBEAT"]
    assert msgs[0].get_srcSystem() == 1


def test_garbage_and_truncation_survive():
    tx, rx = MavCodec(1, 1), MavCodec(255, 190)
    good = tx.encode(_heartbeat())
    rng = np.random.default_rng(0)
    # truncated frame alone: nothing, counted nowhere fatal, and the next datagram still parses
    assert rx.decode_datagram(good[:7]) == []
    assert len(rx.decode_datagram(good)) == 1
    # garbage before and after
    junk = bytes(rng.integers(0, 256, 40, dtype=np.uint8))
    assert len(rx.decode_datagram(junk + good + junk[:5])) == 1
    # bad CRC
    bad = bytearray(good)
    bad[-1] ^= 0xFF
    assert rx.decode_datagram(bytes(bad)) == []
    assert rx.stats.bad_data >= 1
    for _ in range(2000):
        n = int(rng.integers(0, 300))
        rx.decode_datagram(bytes(rng.integers(0, 256, n, dtype=np.uint8)))
    assert len(rx.decode_datagram(good)) == 1


def test_signing_accepts_signed_and_refuses_unsigned_and_wrong_key():
    key = bytes(range(32))
    signed_tx = MavCodec(1, 1, signing_key=key)
    wrong_tx = MavCodec(1, 1, signing_key=bytes(32))
    plain_tx = MavCodec(1, 1)
    rx = MavCodec(2, 191, signing_key=key)
    assert len(rx.decode_datagram(signed_tx.encode(_heartbeat()))) == 1
    assert rx.decode_datagram(plain_tx.encode(_heartbeat())) == []
    assert rx.decode_datagram(wrong_tx.encode(_heartbeat())) == []
    assert rx.stats.unsigned_rejected >= 1


def test_valid_frame_after_junk_with_stray_magic_is_not_swallowed():
    # A stray 0xFD in garbage makes pymavlink read a bogus frame spanning the real one;
    # the codec re-syncs and still delivers the command that followed.
    tx, rx = MavCodec(255, 190), MavCodec(1, 191)
    cmd = mavlink.MAVLink_command_long_message(1, 191, mavlink.MAV_CMD_NAV_LAND, 0, 0, 2, 0, 0, 0, 0, 0)
    good = tx.encode(cmd)
    junk = bytes([0x01, 0xFD, 0x30, 0x00, 0x07])  # magic + a 48-byte payload length
    msgs = rx.decode_datagram(junk + good)
    assert [m.get_type() for m in msgs] == ["COMMAND_LONG"]
    assert msgs[0].param2 == 2
    # two good frames around junk: both, once each
    hb = tx.encode(_heartbeat())
    msgs = rx.decode_datagram(hb + junk + good)
    assert sorted(m.get_type() for m in msgs) == ["COMMAND_LONG", "HEARTBEAT"]


def test_a_datagram_that_is_not_whole_frames_skips_the_byte_parser_but_keeps_its_intact_frames():
    """Garbage is counted once per datagram ("garbage") and never handed to pymavlink's byte-by-byte
    parser; an intact frame inside it is still decoded; whole-frame datagrams take the normal path."""
    from companion.mavlink_codec import frames_chain

    tx, rx = MavCodec(1, 1), MavCodec(255, 190)
    good = tx.encode(_heartbeat())
    cmd = tx.encode(mavlink.MAVLink_command_long_message(1, 191, mavlink.MAV_CMD_NAV_LAND, 0, 0, 2, 0, 0, 0, 0, 0))
    assert frames_chain(good) and frames_chain(good + cmd)
    assert not frames_chain(b"\x00" + good) and not frames_chain(good[:-1]) and not frames_chain(b"")
    calls = []
    real = rx.mav.parse_buffer
    rx.mav.parse_buffer = lambda data: (calls.append(len(data)), real(data))[1]
    rng = np.random.default_rng(3)
    junk = bytes(rng.integers(0, 256, 200, dtype=np.uint8)).replace(b"\xfd", b"\x00").replace(b"\xfe", b"\x00")
    assert rx.decode_datagram(junk) == [] and calls == []  # no magic byte at all: nothing parsed
    msgs = rx.decode_datagram(junk[:50] + cmd + junk[50:80])
    assert [m.get_type() for m in msgs] == ["COMMAND_LONG"] and calls == [len(cmd)]  # only the intact frame
    assert rx.stats.by_reason["garbage"] == 2
    assert len(rx.decode_datagram(good + cmd)) == 2
