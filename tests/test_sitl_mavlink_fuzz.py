"""100 000 random or mutated frames into a sitl port: afterwards it still streams and answers TIMESYNC."""

from __future__ import annotations

import re
import struct
import time

import numpy as np
import pytest

from companion.mavlink_codec import MavCodec, mavlink as M
from sitl_process import MavClient, run_sitl

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(120)]

N_FRAMES = 100_000
# Valid-CRC frames with random payloads for these ids exercise the handlers (NaN, huge values ...);
# commands are only sent mutated (random valid commands could legitimately switch streams off).
RANDOM_PAYLOAD_IDS = [M.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET, M.MAVLINK_MSG_ID_TIMESYNC, M.MAVLINK_MSG_ID_HEARTBEAT,
                      M.MAVLINK_MSG_ID_STATUSTEXT, M.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT, M.MAVLINK_MSG_ID_PARAM_REQUEST_READ,
                      M.MAVLINK_MSG_ID_DEBUG_VECT, 9999]


def _frame(msg_id: int, payload: bytes, seq: int, sysid=1, compid=191) -> bytes:
    hdr = struct.pack("<BBBBBBBHB", 0xFD, len(payload), 0, 0, seq & 0xFF, sysid, compid,
                      msg_id & 0xFFFF, msg_id >> 16)
    crc = M.x25crc(hdr[1:] + payload)
    extra = M.mavlink_map[msg_id].crc_extra if msg_id in M.mavlink_map else 0
    crc.accumulate(bytes([extra]))
    return hdr + payload + struct.pack("<H", crc.crc)


def _corpus(rng: np.random.Generator) -> list[bytes]:
    codec = MavCodec(1, 191)
    good = [
        codec.encode(M.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3)),
        codec.encode(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 4, 6, 0, 0, 0, 0)),
        codec.encode(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0, 30, -1, 0, 0, 0, 0, 0)),
        codec.encode(M.MAVLink_set_attitude_target_message(0, 1, 1, 7, [1, 0, 0, 0], 0, 0, 0, 0.5)),
        codec.encode(M.MAVLink_timesync_message(0, 5)),
        codec.encode(M.MAVLink_param_set_message(1, 1, b"COM_OF_LOSS_T", 0.1, 9)),
    ]
    out = []
    for i in range(N_FRAMES):
        k = i % 5
        if k == 0:  # random garbage of random length
            out.append(rng.bytes(int(rng.integers(1, 280))))
        elif k == 1:  # a valid frame with a few flipped bytes (bad CRC, bad length, bad magic ...)
            b = bytearray(good[int(rng.integers(len(good)))])
            for _ in range(int(rng.integers(1, 4))):
                b[int(rng.integers(len(b)))] ^= int(rng.integers(1, 256))
            out.append(bytes(b))
        elif k == 2:  # truncated
            g = good[int(rng.integers(len(good)))]
            out.append(g[: int(rng.integers(1, len(g)))])
        elif k == 3:  # CRC-valid frame, random payload of a random length (unknown ids included)
            mid = RANDOM_PAYLOAD_IDS[int(rng.integers(len(RANDOM_PAYLOAD_IDS)))]
            out.append(_frame(mid, rng.bytes(int(rng.integers(0, 60))), i))
        else:  # several frames glued together, one broken in the middle
            parts = [good[int(rng.integers(len(good)))] for _ in range(3)]
            parts[1] = parts[1][: len(parts[1]) // 2]
            out.append(b"".join(parts)[:1400] if k else b"")
    return out


def test_100k_random_and_mutated_frames_then_still_streams_and_answers_timesync():
    rng = np.random.default_rng(1234)
    corpus = _corpus(rng)
    with run_sitl("px4", "thesis") as sp:
        cl = MavClient(sp.api_port, sysid=1, compid=191)
        try:
            cl.wait_peer()
            t0 = time.monotonic()
            # frames go out glued in datagrams of 1..20 (as a serial-to-UDP bridge would), ~1.4 kB max
            n_dgrams = 0
            lost_pings = 0
            i = 0
            while i < len(corpus):
                k = int(rng.integers(1, 21))
                chunk = b"".join(corpus[i:i + k])[:1400]
                i += k
                cl.send_raw(chunk)
                n_dgrams += 1
                if n_dgrams % 200 == 0:
                    # flow control: a TIMESYNC ping answered means everything before it was parsed,
                    # so the sim's socket buffer never overflows whatever the machine's load
                    tag = 10_000_000 + n_dgrams
                    cl.send(M.MAVLink_timesync_message(0, tag))
                    if cl.wait_for("TIMESYNC", 5.0, lambda m, tag=tag: m.ts1 == tag) is None:
                        lost_pings += 1
            send_s = time.monotonic() - t0
            cl.recv_all(1.0)
            assert sp.alive(), "sitl died"
            # still streams
            att = [m for m in cl.recv_all(1.0) if m.get_type() == "ATTITUDE_QUATERNION"]
            assert len(att) >= 20
            # still answers TIMESYNC
            cl.send(M.MAVLink_timesync_message(0, 424242))
            ts = cl.wait_for("TIMESYNC", 2.0, lambda m: m.ts1 == 424242 and m.tc1 > 0)
            assert ts is not None
        finally:
            cl.close()
        sp.proc.terminate()
        _, err = sp.proc.communicate(timeout=10)
    # the status line counted the garbage (not necessarily all: UDP may drop when the buffer is full)
    rx = [int(x) for x in re.findall(r" rx=(\d+)", err)]
    bad = [int(x) for x in re.findall(r"bad\(frames=(\d+)", err)]
    assert rx and rx[-1] >= 0.9 * n_dgrams, err[-2000:]  # (nearly) all of them reached the parser
    assert bad and bad[-1] > 5_000, err[-2000:]
    assert send_s < 90
    assert lost_pings <= 2  # it kept answering all along (a ping may drown in a full buffer)
