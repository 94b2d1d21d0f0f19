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
