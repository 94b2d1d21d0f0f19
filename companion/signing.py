"""MAVLink 2 signing keys: load a key file safely, make a new one.

A signing key is 32 secret bytes shared by every party allowed to command the
vehicle (companion, autopilot, GCS).  The codec does the signing itself
(``MavCodec(..., signing_key=key)``); this module only gets the key to it.

Key file formats (detected in this order):

1. **raw**: exactly 32 bytes, any values (``head -c 32 /dev/urandom``);
2. **hex**: 64 hexadecimal digits, surrounding whitespace / newline ignored;
3. **base64**: standard base64 of the 32 bytes (44 characters with ``=``
   padding), surrounding whitespace ignored.

Lines starting with ``#`` are ignored in the hex and base64 forms, so a key
file can carry a comment.  :func:`create_key_file` writes the hex form.

MAVProxy (``signing setup <passphrase>``) and QGroundControl derive the key as
SHA-256 of a passphrase; :func:`key_from_passphrase` does the same so one
passphrase configures all three (``create_key_file(path, passphrase=...)``).

A key file that group or others may read or write (``mode & 0o077``) is
refused: anyone who can read it can fly the vehicle.  So is a missing file, a
directory, or content that is none of the three forms.  Every refusal is a
:class:`SigningKeyError` whose message names the file and says what to do.
"""

from __future__ import annotations

import base64
import binascii
import hashlib
import os
import secrets
import stat
from pathlib import Path

KEY_LEN = 32


class SigningKeyError(ValueError):
    """The key file is unusable; ``str(err)`` is one line naming the file."""


def key_from_passphrase(passphrase: str) -> bytes:
    """SHA-256 of the UTF-8 passphrase: the key MAVProxy's ``signing setup`` uses."""
    if not passphrase:
        raise SigningKeyError("signing passphrase must not be empty")
    return hashlib.sha256(passphrase.encode("utf-8")).digest()


def parse_key(data: bytes, source: str = "<key>") -> bytes:
    """Decode key file content (raw / hex / base64, see module doc) to 32 bytes."""
    if len(data) == KEY_LEN:
        return bytes(data)
    try:
        text = data.decode("ascii")
    except UnicodeDecodeError:
        raise SigningKeyError(
            f"{source}: not a signing key: {len(data)} bytes of binary data "
            f"(expected {KEY_LEN} raw bytes, 64 hex digits or base64 of 32 bytes)"
        ) from None
    body = "".join(
        line.strip() for line in text.splitlines() if line.strip() and not line.strip().startswith("#")
    )
    if len(body) == 2 * KEY_LEN:
        try:
            return bytes.fromhex(body)
        except ValueError:
            pass
    try:
        raw = base64.b64decode(body, validate=True)
    except (binascii.Error, ValueError):
        raw = b""
    if len(raw) == KEY_LEN:
        return raw
    raise SigningKeyError(
        f"{source}: not a signing key (expected {KEY_LEN} raw bytes, 64 hex digits or "
        f"base64 of {KEY_LEN} bytes; got {len(data)} bytes)"
    )


def check_permissions(path: str | Path) -> None:
    """Refuse a key file group/others can read or write, or that is not a regular file."""
    p = Path(path)
    try:
        st = p.stat()
    except FileNotFoundError:
        raise SigningKeyError(
            f"{p}: signing key file not found (create one with: "
            f"python -m companion.signing --create {p})"
        ) from None
    except OSError as err:
        raise SigningKeyError(f"{p}: cannot stat signing key file ({err.strerror})") from None
    if not stat.S_ISREG(st.st_mode):
        raise SigningKeyError(f"{p}: signing key must be a regular file")
    if st.st_mode & 0o077:
        raise SigningKeyError(
            f"{p}: signing key file is accessible by group/others (mode {stat.S_IMODE(st.st_mode):04o}); "
            f"run: chmod 600 {p}"
        )


def load_key(path: str | Path) -> bytes:
    """Read and validate a key file; returns the 32-byte key or raises SigningKeyError."""
    p = Path(path)
    check_permissions(p)
    try:
        data = p.read_bytes()
    except OSError as err:
        raise SigningKeyError(f"{p}: cannot read signing key file ({err.strerror})") from None
    return parse_key(data, str(p))


def create_key_file(
    path: str | Path,
    key: bytes | None = None,
    *,
    passphrase: str | None = None,
    overwrite: bool = False,
) -> bytes:
    """Write a key file (hex, mode 0600) and return the key.

    The key is ``key`` if given, else SHA-256 of ``passphrase`` if given, else
    32 random bytes.  The file is created with 0600 from the start (never
    world-readable, not even for an instant) and an existing file is kept
    unless ``overwrite``.
    """
    if key is not None and passphrase is not None:
        raise ValueError("give key or passphrase, not both")
    if passphrase is not None:
        key = key_from_passphrase(passphrase)
    if key is None:
        key = secrets.token_bytes(KEY_LEN)
    if len(key) != KEY_LEN:
        raise SigningKeyError(f"signing key must be {KEY_LEN} bytes, got {len(key)}")
    p = Path(path)
    flags = os.O_WRONLY | os.O_CREAT | (os.O_TRUNC if overwrite else os.O_EXCL)
    try:
        fd = os.open(p, flags, 0o600)
    except FileExistsError:
        raise SigningKeyError(f"{p}: already exists (refusing to overwrite a signing key)") from None
    try:
        os.fchmod(fd, 0o600)  # O_CREAT's mode is masked by umask; an existing file keeps its mode
        os.write(fd, (key.hex() + "\n").encode("ascii"))
    finally:
        os.close(fd)
    return key


def harden_signature_check(mav: object) -> None:
    """Make a pymavlink ``MAVLink`` object verify the signature *before* trusting its timestamp.

    pymavlink's ``check_signature`` (2.4.x) records a stream's timestamp before
    it compares the signature, so one forged frame (no key needed) carrying a
    far-future timestamp makes every later, correctly signed frame of that
    (link, system, component) stream look replayed: a one-packet denial of
    service against GCS commands.  This replaces the method on ``mav`` with
    one that checks the HMAC first and only then the timestamp rules (newer
    than the stream's last; a new stream at most a minute behind our clock).
    Call it on ``codec.mav`` after enabling signing.
    """
    import hashlib as _hashlib
    import struct as _struct

    signing = mav.signing  # type: ignore[attr-defined]

    def check_signature(msgbuf: bytearray, srcSystem: int, srcComponent: int) -> bool:
        key = signing.secret_key
        if key is None or len(msgbuf) < 13:
            return False
        if _hashlib.sha256(key + bytes(msgbuf[:-6])).digest()[:6] != bytes(msgbuf[-6:]):
            return False  # forged or damaged: must not touch any stream state
        link_id = msgbuf[-13]
        tlow, thigh = _struct.unpack("<IH", bytes(msgbuf[-12:-6]))
        timestamp = tlow + (thigh << 32)
        stream_key = (link_id, srcSystem, srcComponent)
        last = signing.stream_timestamps.get(stream_key)
        if last is not None:
            if timestamp <= last:
                return False  # replayed
        elif timestamp + 6000 * 1000 < signing.timestamp:
            return False  # a "new" stream more than a minute old: a recording
        signing.stream_timestamps[stream_key] = timestamp
        signing.timestamp = max(signing.timestamp, timestamp)
        return True

    mav.check_signature = check_signature  # type: ignore[attr-defined]


def main(argv: list[str] | None = None) -> int:
    """``python -m companion.signing --create FILE [--passphrase P]`` / ``--check FILE``."""
    import argparse
    import sys

    ap = argparse.ArgumentParser(
        prog="python -m companion.signing",
        description="Create or check a MAVLink 2 signing key file (32 bytes, hex, mode 0600).",
    )
    g = ap.add_mutually_exclusive_group(required=True)
    g.add_argument("--create", metavar="FILE", help="write a new key file (random unless --passphrase)")
    g.add_argument("--check", metavar="FILE", help="validate a key file and print its fingerprint")
    ap.add_argument("--passphrase", help="derive the key as SHA-256(passphrase), as MAVProxy does")
    ap.add_argument("--force", action="store_true", help="overwrite an existing file")
    args = ap.parse_args(argv)
    try:
        if args.create:
            key = create_key_file(args.create, passphrase=args.passphrase, overwrite=args.force)
            path = args.create
        else:
            key = load_key(args.check)
            path = args.check
    except SigningKeyError as err:
        print(f"signing key error: {err}", file=sys.stderr)
        return 2
    # A fingerprint lets two machines compare keys without showing them.
    print(f"{path}: ok, fingerprint sha256:{hashlib.sha256(key).hexdigest()[:16]}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
