"""The one MAVLink 2 codec of precland, shared by the companion and ``sitl``.

Built on pymavlink's generated ``MAVLink`` class (ardupilotmega dialect, which
includes common).  No ``mavutil`` global state and no blocking receive loop:
bytes in, messages out.  It survives garbage: robust parsing turns bad bytes
into counted errors, and the parser buffer is cleared at the end of every
datagram so a truncated frame cannot swallow the next datagram's start.

``MAVLINK20=1`` must be in the environment before pymavlink is imported for
the first time anywhere in the process; importing this module first sets it.
"""

from __future__ import annotations

import os

os.environ["MAVLINK20"] = "1"

import time  # noqa: E402
from dataclasses import dataclass, field  # noqa: E402
from typing import TYPE_CHECKING, Callable  # noqa: E402

from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

if TYPE_CHECKING:
    from companion.signing_state import SigningState

MAVLinkMessage = mavlink.MAVLink_message
MAVError = mavlink.MAVError

# MAVLink epoch for signing timestamps: 2015-01-01, in 10 us units.
_SIGNING_EPOCH_S = 1420070400


@dataclass
class CodecStats:
    """Counters shown in status lines; every rejected byte lands in one of them."""

    messages: int = 0
    bad_data: int = 0
    bad_signature: int = 0
    unsigned_rejected: int = 0
    datagrams: int = 0
    bytes_in: int = 0
    by_reason: dict[str, int] = field(default_factory=dict)
    # With signing on: frames refused for their signature, once per frame and by kind
    # (REFUSED_KINDS); ``bad_signature`` / ``unsigned_rejected`` above count pymavlink's reports,
    # which can see one frame more than once.
    refused: dict[str, int] = field(default_factory=dict)

    def count_bad(self, reason: str) -> None:
        self.bad_data += 1
        key = reason.split(" ")[0] if reason else "unknown"
        if "signature" in reason.lower():
            self.bad_signature += 1
            key = "signature"
        self.by_reason[key] = self.by_reason.get(key, 0) + 1


# Why a frame was refused by signing: no signature (and its message must be signed), a signature
# that is not ours (another key, a damaged or forged frame), or ours but not newer than the last one
# of its stream (link, system, component) or a new stream older than a minute: a recording replayed.
REFUSED_KINDS = ("unsigned", "bad_signature", "replayed")


class MavCodec:
    """Encoder / decoder for one MAVLink identity (system id, component id).

    ``signing_key`` (32 bytes) turns on MAVLink 2 signing: outgoing frames are
    signed, and incoming unsigned or wrongly signed frames are rejected
    unless ``accept_unsigned`` says otherwise for that message id.
    """

    def __init__(
        self,
        system_id: int,
        component_id: int,
        *,
        signing_key: bytes | None = None,
        link_id: int = 0,
        accept_unsigned: Callable[[int], bool] | None = None,
    ) -> None:
        self.mav = mavlink.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
        self.mav.robust_parsing = True
        self.stats = CodecStats()
        self._refused_now: set[bytes] = set()
        self.system_id = system_id
        self.component_id = component_id
        if signing_key is not None:
            self.enable_signing(signing_key, link_id=link_id, accept_unsigned=accept_unsigned)

    # ------------------------------------------------------------------ signing
    def enable_signing(
        self,
        key: bytes,
        *,
        link_id: int = 0,
        accept_unsigned: Callable[[int], bool] | None = None,
    ) -> None:
        if len(key) != 32:
            raise ValueError(f"MAVLink signing key must be 32 bytes, got {len(key)}")
        s = self.mav.signing
        s.secret_key = bytes(key)
        s.link_id = link_id
        s.sign_outgoing = True
        s.timestamp = int((time.time() - _SIGNING_EPOCH_S) * 100_000)

        def _allow(_mav: object, msg_id: int) -> bool:
            ok = bool(accept_unsigned and accept_unsigned(msg_id))
            if not ok:
                self.stats.unsigned_rejected += 1
            return ok

        s.allow_unsigned_callback = _allow
        # pymavlink records a stream's timestamp before checking the HMAC: one forged
        # frame with a future timestamp would block every later signed command.
        from companion.signing import harden_signature_check

        harden_signature_check(self.mav)

    @property
    def signing(self) -> bool:
        return self.mav.signing.secret_key is not None

    def signing_snapshot(self) -> "SigningState":
        """Our signing clock and each stream's last accepted timestamp (companion.signing_state)."""
        from companion.signing_state import SigningState

        s = self.mav.signing
        return SigningState(int(s.timestamp), dict(s.stream_timestamps))

    def restore_signing(self, state: "SigningState") -> None:
        """Continue from a stored signing clock (a restart): our outgoing timestamp never goes back
        behind what we already sent, even when the wall clock did (a Pi without RTC), and each known
        stream must be newer than its last accepted frame, so a command recorded before the restart
        is refused as replayed instead of passing the new-stream minute."""
        s = self.mav.signing
        s.timestamp = max(int(s.timestamp), int(state.timestamp) + 1)
        for key, ts in state.streams.items():
            s.stream_timestamps[key] = max(int(ts), s.stream_timestamps.get(key, 0))

    # ----------------------------------------------------------------- encode
    def encode(self, msg: MAVLinkMessage) -> bytes:
        """Pack ``msg`` with this codec's identity and sequence number."""
        return bytes(msg.pack(self.mav))

    def encode_as(self, msg: MAVLinkMessage, system_id: int, component_id: int) -> bytes:
        """Pack with another identity (the sitl target vehicle speaks as its own system)."""
        src_s, src_c = self.mav.srcSystem, self.mav.srcComponent
        self.mav.srcSystem, self.mav.srcComponent = system_id, component_id
        try:
            return bytes(msg.pack(self.mav))
        finally:
            self.mav.srcSystem, self.mav.srcComponent = src_s, src_c

    # ----------------------------------------------------------------- decode
    def decode_datagram(self, data: bytes) -> list[MAVLinkMessage]:
        """All good messages in one datagram; garbage is counted, never raised.

        The parser buffer is cleared afterwards: a UDP datagram carries whole
        frames, so leftover bytes are a truncated frame, not a prefix of the
        next datagram.

        A datagram that is not a chain of whole frames of known messages never
        reaches pymavlink's parser as a whole: that parser walks garbage byte by
        byte in Python (~100-300 us a datagram), so a flood of junk on the port
        (a fuzzer, a misrouted stream) would eat the control loop's CPU.  Only
        the frames in it whose checksum holds are decoded (:meth:`_resync`), and
        the datagram is counted once as ``garbage``.
        """
        self.stats.datagrams += 1
        self.stats.bytes_in += len(data)
        self._refused_now: set[bytes] = set()  # a refused frame is counted once
        if not frames_chain(data):
            self.stats.count_bad("garbage")
            return self._resync(data, [])
        bad_before = self.stats.bad_data
        out = self._feed(data)
        self.reset_parser()
        if self.stats.bad_data != bad_before:
            out.extend(self._resync(data, out))
        return out

    def _resync(self, data: bytes, already: list[MAVLinkMessage]) -> list[MAVLinkMessage]:
        """Intact frames the first pass lost behind garbage (or that no first pass was given).

        pymavlink's robust parser takes a stray 0xFD in garbage for a frame
        start, reads a "frame" that spans the next real one, fails its CRC and
        skips it all: a valid command after junk in the same datagram is lost.
        Here every magic byte is tried as a start (found with ``bytes.find``, not
        byte by byte), and only frames of a known message whose checksum holds
        (and that the first pass did not already decode) are decoded.
        """
        seen = {bytes(m.get_msgbuf()) for m in already} | self._refused_now  # refused for its signature: once
        found: list[MAVLinkMessage] = []
        i, n = 0, len(data)
        while i < n:
            a, b = data.find(b"\xfd", i), data.find(b"\xfe", i)
            i = min(a, b) if a >= 0 and b >= 0 else max(a, b)
            if i < 0:
                break
            length = frame_length(data[i:i + 3])
            frame = data[i : i + length]
            if length and len(frame) == length and _known_id(frame) and frame_crc_ok(frame):
                if frame not in seen:
                    found.extend(self._feed(frame))
                    self.reset_parser()
                i += length
            else:
                i += 1
        return found

    def decode_stream(self, data: bytes) -> list[MAVLinkMessage]:
        """For byte streams (TCP, serial): keep partial frames between calls."""
        self.stats.bytes_in += len(data)
        self._refused_now = set()  # a byte stream parses each frame once
        return self._feed(data)

    def _feed(self, data: bytes) -> list[MAVLinkMessage]:
        out: list[MAVLinkMessage] = []
        try:
            msgs = self.mav.parse_buffer(data)
        except MAVError as err:  # pymavlink raises for some header faults even when robust
            self.stats.count_bad(str(getattr(err, "message", err)))
            self.reset_parser()
            return out
        except Exception as err:  # noqa: BLE001 - a parser bug must not kill a flight
            self.stats.count_bad(f"parser {type(err).__name__}")
            self.reset_parser()
            return out
        for m in msgs or ():
            if m.get_type() == "BAD_DATA":
                reason = str(getattr(m, "reason", ""))
                self.stats.count_bad(reason)
                if reason == "Invalid signature" and self.signing:
                    self._count_refused(bytes(m.data))
                continue
            self.stats.messages += 1
            out.append(m)
        return out

    def refusal_kind(self, frame: bytes) -> str:
        """Which of REFUSED_KINDS a frame refused by signing is (its HMAC decides forged or replayed)."""
        if len(frame) < 3 or frame[0] != 0xFD or not frame[2] & 0x01 or len(frame) < 25:
            return "unsigned"
        import hashlib

        key = self.mav.signing.secret_key
        if hashlib.sha256(key + frame[:-6]).digest()[:6] != frame[-6:]:
            return "bad_signature"
        return "replayed"

    def _count_refused(self, frame: bytes) -> None:
        if frame in self._refused_now:
            return
        self._refused_now.add(frame)
        kind = self.refusal_kind(frame)
        self.stats.refused[kind] = self.stats.refused.get(kind, 0) + 1

    def reset_parser(self) -> None:
        self.mav.buf = bytearray()
        self.mav.buf_index = 0
        self.mav.expected_length = mavlink.HEADER_LEN_V1 + 2
        self.mav.have_prefix_error = False


def frame_length(data: bytes) -> int:
    """Length of the MAVLink frame whose header starts at ``data[0]`` (0 if none starts there)."""
    if len(data) >= 3 and data[0] == 0xFD:
        return 10 + data[1] + 2 + (13 if data[2] & 0x01 else 0)
    if len(data) >= 2 and data[0] == 0xFE:
        return 6 + data[1] + 2
    return 0


def _known_id(frame: bytes) -> bool:
    """The message id in a frame header (``frame_length`` > 0) is one the dialect knows."""
    if frame[0] == 0xFD:
        return len(frame) >= 10 and (frame[7] | frame[8] << 8 | frame[9] << 16) in mavlink.mavlink_map
    return len(frame) >= 6 and frame[5] in mavlink.mavlink_map


def frames_chain(data: bytes) -> bool:
    """``data`` is whole MAVLink frames of known messages back to back, nothing else (checksums not
    checked): what a sender's datagram is, and the only kind worth the full parser."""
    i, n = 0, len(data)
    if n == 0:
        return False
    while i < n:
        c = data[i]
        if c == 0xFD:
            if n - i < 12 or data[i + 2] & ~0x01:
                return False
            length = 12 + data[i + 1] + (13 if data[i + 2] & 0x01 else 0)
            if (data[i + 7] | data[i + 8] << 8 | data[i + 9] << 16) not in mavlink.mavlink_map:
                return False
        elif c == 0xFE:
            if n - i < 8 or data[i + 5] not in mavlink.mavlink_map:
                return False
            length = 8 + data[i + 1]
        else:
            return False
        i += length
    return i == n


def frame_crc_ok(frame: bytes) -> bool:
    """MAVLink checksum (X.25 + the message's CRC_EXTRA) of one whole frame; unknown ids fail."""
    if len(frame) < 8:
        return False
    if frame[0] == 0xFD:
        n, hdr, msgid = frame[1], 10, frame[7] | frame[8] << 8 | frame[9] << 16
    else:
        n, hdr, msgid = frame[1], 6, frame[5]
    if len(frame) < hdr + n + 2:
        return False
    cls = mavlink.mavlink_map.get(msgid)
    if cls is None:
        return False
    crc = mavlink.x25crc(frame[1 : hdr + n])
    crc.accumulate(bytes([cls.crc_extra]))
    return crc.crc == (frame[hdr + n] | frame[hdr + n + 1] << 8)


def is_for(msg: MAVLinkMessage, system_id: int, component_id: int) -> bool:
    """True if a message with target fields addresses (system, component) or broadcasts."""
    ts = getattr(msg, "target_system", 0)
    tc = getattr(msg, "target_component", 0)
    return ts in (0, system_id) and tc in (0, component_id)


def target_of(msg: MAVLinkMessage) -> tuple[int, int] | None:
    """(target_system, target_component) if the message has them, else None (broadcast)."""
    if not hasattr(msg, "target_system"):
        return None
    return int(msg.target_system), int(getattr(msg, "target_component", 0))
