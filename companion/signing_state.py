"""MAVLink 2 signing timestamps kept across restarts (the spec's "store the timestamp persistently").

Signing refuses a replayed frame because its timestamp is not newer than the last one seen on its
stream (link id, system, component).  Those last timestamps live in memory: a daemon restarted by
systemd forgets them, and for a stream it has not seen the rule is only "within a minute of our own
clock", so a signed command recorded off the air and sent again within a minute of the restart
would be obeyed.  And our own outgoing timestamp starts from the wall clock, which on a Raspberry
Pi without a real-time clock can start behind the last one we sent (then the autopilot and the GCS
refuse our frames as replays).  MAVLink's signing spec asks for the timestamp to be stored
persistently for both reasons.

This module is the store: one small JSON file (mode 0600, written atomically: a temporary file in
the same directory, then ``os.replace``), per link endpoint ``{"timestamp": ours, "streams":
{"link,sys,comp": last}}``.  A missing file is a first start; an unreadable or malformed one is
reported (one line naming the file) and ignored: the daemon then runs with the spec's in-memory
rule, as before this store existed, rather than refusing to start on a corrupt state file.
"""

from __future__ import annotations

import json
import logging
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

log = logging.getLogger(__name__)

StreamKey = tuple[int, int, int]  # (link id, system id, component id), pymavlink's stream key


@dataclass(frozen=True)
class SigningState:
    """One endpoint's signing clock: our last outgoing timestamp and each stream's last accepted one
    (MAVLink units: 10 us since 2015-01-01)."""

    timestamp: int = 0
    streams: dict[StreamKey, int] = field(default_factory=dict)


def _parse(raw: object, source: str) -> dict[str, SigningState]:
    if not isinstance(raw, dict):
        raise ValueError("expected a JSON object of endpoints")
    out: dict[str, SigningState] = {}
    for name, ep in raw.items():
        if not isinstance(ep, dict) or not isinstance(ep.get("timestamp", 0), int):
            raise ValueError(f"endpoint {name!r}: expected {{'timestamp': int, 'streams': {{...}}}}")
        streams: dict[StreamKey, int] = {}
        for key, ts in (ep.get("streams") or {}).items():
            parts = str(key).split(",")
            if len(parts) != 3 or not isinstance(ts, int):
                raise ValueError(f"endpoint {name!r}: bad stream {key!r}: {ts!r}")
            streams[(int(parts[0]), int(parts[1]), int(parts[2]))] = ts
        out[str(name)] = SigningState(int(ep.get("timestamp", 0)), streams)
    return out


def load_signing_state(path: str | Path) -> dict[str, SigningState]:
    """The stored signing clocks by endpoint name; {} for a first start or an unusable file (logged)."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        return {}
    except OSError as err:
        log.warning("MAVLink signing state %s unreadable (%s): replay protection across this restart "
                    "is the in-memory rule only", p, err.strerror or err)
        return {}
    try:
        return _parse(json.loads(text), str(p))
    except (ValueError, TypeError) as err:
        log.warning("MAVLink signing state %s is malformed (%s): ignored; replay protection across this "
                    "restart is the in-memory rule only", p, err)
        return {}


def save_signing_state(path: str | Path, states: dict[str, SigningState], *, fsync: bool = False) -> None:
    """Write ``states`` atomically with mode 0600 (the file tells nothing secret, but it is ours).

    ``fsync`` only at shutdown: on ext4 an fsync commits the journal with every dirty page of the
    file system (the flight record's), and a periodic one stalled sitl and the daemon for a second
    in a real-time landing.  Without it a power cut can leave the previous state (or a torn file,
    which the loader names and ignores)."""
    p = Path(path)
    body = {name: {"timestamp": int(s.timestamp),
                   "streams": {f"{k[0]},{k[1]},{k[2]}": int(v) for k, v in sorted(s.streams.items())}}
            for name, s in sorted(states.items())}
    fd, tmp = tempfile.mkstemp(prefix=".signing-state-", dir=str(p.parent))
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            json.dump(body, f, sort_keys=True)
            f.write("\n")
            f.flush()
            if fsync:
                os.fsync(f.fileno())
        os.chmod(tmp, 0o600)
        os.replace(tmp, p)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
