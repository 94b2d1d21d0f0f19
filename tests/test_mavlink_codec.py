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
