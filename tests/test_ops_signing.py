"""Signing key files and MAVLink 2 signing at the codec level (issue 5, Security)."""

import base64
import os
import stat
import struct

import pytest

from companion.mavlink_codec import MavCodec, mavlink
from companion.signing import (
    SigningKeyError,
    create_key_file,
    key_from_passphrase,
    load_key,
    main as signing_main,
    parse_key,
)

KEY = bytes(range(1, 33))


def _write(path, data: bytes, mode=0o600):
    path.write_bytes(data)
    os.chmod(path, mode)
    return path


@pytest.mark.parametrize(
    "content",
    [KEY, KEY.hex().encode(), (KEY.hex().upper() + "\n").encode(), base64.b64encode(KEY) + b"\n",
     b"# precland key\n" + KEY.hex().encode() + b"\n"],
    ids=["raw", "hex", "hex-upper-newline", "base64", "hex-with-comment"],
)
def test_load_key_accepts_the_documented_forms(tmp_path, content):
    assert load_key(_write(tmp_path / "k", content)) == KEY


@pytest.mark.parametrize("mode", [0o644, 0o640, 0o604, 0o620, 0o602, 0o660])
def test_key_file_accessible_by_others_is_refused(tmp_path, mode):
    p = _write(tmp_path / "k", KEY.hex().encode(), mode)
    with pytest.raises(SigningKeyError, match="chmod 600"):
        load_key(p)


def test_missing_and_malformed_keys_are_refused(tmp_path):
    with pytest.raises(SigningKeyError, match="not found"):
        load_key(tmp_path / "nope")
    for bad in [b"", b"abc", KEY[:31], KEY + b"x", b"zz" * 32, base64.b64encode(KEY[:16]), bytes(range(200, 250))]:
        with pytest.raises(SigningKeyError, match="not a signing key"):
            load_key(_write(tmp_path / "bad", bad))
    (tmp_path / "dir").mkdir(mode=0o700)
    with pytest.raises(SigningKeyError, match="regular file"):
        load_key(tmp_path / "dir")


def test_create_key_file_is_private_and_round_trips(tmp_path):
    old = os.umask(0o000)  # even a permissive umask must not leak the key
    try:
        p = tmp_path / "new.key"
        key = create_key_file(p)
    finally:
        os.umask(old)
    assert stat.S_IMODE(p.stat().st_mode) == 0o600
    assert load_key(p) == key and len(key) == 32
    with pytest.raises(SigningKeyError, match="already exists"):
        create_key_file(p)
    assert create_key_file(p, passphrase="hunter2", overwrite=True) == key_from_passphrase("hunter2")
    assert load_key(p) != key


def test_passphrase_key_is_sha256_like_mavproxy():
    import hashlib

    assert key_from_passphrase("secret") == hashlib.sha256(b"secret").digest()


def test_cli_create_and_check(tmp_path, capsys):
    p = tmp_path / "cli.key"
    assert signing_main(["--create", str(p)]) == 0
    assert signing_main(["--check", str(p)]) == 0
    assert "fingerprint" in capsys.readouterr().out
    os.chmod(p, 0o644)
    assert signing_main(["--check", str(p)]) == 2
    assert "chmod 600" in capsys.readouterr().err


def _land_cmd():
    return mavlink.MAVLink_command_long_message(1, 191, mavlink.MAV_CMD_NAV_LAND, 0, 0, 2, 0, 0, 0, 0, 0)


def _is_signed(frame: bytes) -> bool:
    # MAVLink 2 header byte 2 = incompat_flags; bit 0 = signed; signed frames end in 13 bytes
    return frame[0] == 0xFD and bool(frame[2] & mavlink.MAVLINK_IFLAG_SIGNED)


def test_outgoing_frames_are_signed_with_the_file_key(tmp_path):
    key = create_key_file(tmp_path / "k")
    tx = MavCodec(1, 191, signing_key=load_key(tmp_path / "k"))
    frame = tx.encode(_land_cmd())
    assert _is_signed(frame)
    # the 6-byte signature is SHA-256(key + frame without signature)[:6] (MAVLink 2 spec)
    import hashlib

    assert frame[-6:] == hashlib.sha256(key + frame[:-6]).digest()[:6]
    plain = MavCodec(1, 191).encode(_land_cmd())
    assert not _is_signed(plain)


def test_companion_codec_refuses_unsigned_wrong_key_tampered_and_replayed_commands():
    companion = MavCodec(1, 191, signing_key=KEY)
    gcs = MavCodec(255, 190, signing_key=KEY)
    good = gcs.encode(_land_cmd())
    assert [m.get_type() for m in companion.decode_datagram(good)] == ["COMMAND_LONG"]
    # unsigned
    assert companion.decode_datagram(MavCodec(255, 190).encode(_land_cmd())) == []
    assert companion.stats.unsigned_rejected >= 1
    # signed with another key
    assert companion.decode_datagram(MavCodec(255, 191, signing_key=bytes(32)).encode(_land_cmd())) == []
    # tampered payload (param2 changed) with the original signature
    tampered = bytearray(gcs.encode(_land_cmd()))
    tampered[10 + 4] ^= 0x01  # first payload float byte
    assert companion.decode_datagram(bytes(tampered)) == []
    # replay of an already accepted frame: its timestamp is not newer -> refused
    assert companion.decode_datagram(good) == []
    # and a fresh, correctly signed command still gets through afterwards
    assert len(companion.decode_datagram(gcs.encode(_land_cmd()))) == 1


def _forged_future_command():
    attacker = MavCodec(255, 190, signing_key=bytes(32))  # does not know the key
    attacker.mav.signing.timestamp += 10**12  # ~115 days ahead
    return attacker.encode(_land_cmd())


def test_stock_pymavlink_is_blocked_by_one_forged_future_frame():
    """Documents the pymavlink weakness harden_signature_check fixes (if this starts failing, pymavlink fixed it)."""
    from companion.mavlink_codec import mavlink

    stock = mavlink.MAVLink(None, srcSystem=1, srcComponent=191)  # pymavlink as shipped
    stock.robust_parsing = True
    stock.signing.secret_key = KEY
    stock.signing.allow_unsigned_callback = lambda _mav, _msg_id: False
    gcs = MavCodec(255, 190, signing_key=KEY)

    def good_messages(data):
        return [m for m in (stock.parse_buffer(data) or []) if m.get_type() != "BAD_DATA"]

    assert good_messages(_forged_future_command()) == []
    assert good_messages(gcs.encode(_land_cmd())) == []  # legit command now refused


def test_codec_with_signing_is_immune_to_the_forged_future_frame():
    companion = MavCodec(1, 191, signing_key=KEY)  # enable_signing hardens the check itself
    gcs = MavCodec(255, 190, signing_key=KEY)
    assert companion.decode_datagram(_forged_future_command()) == []
    assert len(companion.decode_datagram(gcs.encode(_land_cmd()))) == 1


def test_hardened_check_ignores_forgeries_and_still_refuses_replays():
    from companion.signing import harden_signature_check

    companion = MavCodec(1, 191, signing_key=KEY)
    harden_signature_check(companion.mav)
    gcs = MavCodec(255, 190, signing_key=KEY)
    assert companion.decode_datagram(_forged_future_command()) == []
    good = gcs.encode(_land_cmd())
    assert len(companion.decode_datagram(good)) == 1  # the forgery changed nothing
    assert companion.decode_datagram(good) == []  # replay still refused
    assert companion.decode_datagram(MavCodec(255, 190).encode(_land_cmd())) == []  # unsigned still refused
    assert len(companion.decode_datagram(gcs.encode(_land_cmd()))) == 1
    # a recording older than a minute, from a stream never seen, is refused
    old = MavCodec(255, 191, signing_key=KEY)
    old.mav.signing.timestamp -= 100 * 60 * 100_000  # 100 min ago in 10 us units
    assert companion.decode_datagram(old.encode(_land_cmd())) == []
