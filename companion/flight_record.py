"""Flight records: every MAVLink message in and out (.tlog) plus the landing core's inputs and outputs (.jsonl).

One record is a directory ``<record_dir>/landing-<UTC stamp>/`` with

``flight.tlog``
    pymavlink / MAVProxy telemetry-log format: for every MAVLink frame, an
    8-byte big-endian UNIX timestamp in microseconds followed by the raw frame
    exactly as it went over the wire (signature included).  Readable by
    ``pymavlink.mavutil.mavlink_connection(path)``, MAVExplorer and
    ``mavlogdump.py``.  The tlog has no direction field: outgoing frames are
    the ones whose source is the companion (component 191).

``events.jsonl``
    one JSON object per line, in the order the calls happened, each with
    ``"kind"`` and ``"t"`` (companion monotonic seconds when it was recorded).
    This is the schema :mod:`companion.replay` reads; ``SCHEMA_VERSION`` is
    bumped on any incompatible change.

    ``header``     first line: ``v`` (schema version), ``unix_s`` and
                   ``mono_to_unix_s`` (add to ``t`` to get UNIX time, the tlog
                   clock), ``autopilot`` ("px4" | "ardupilot"),
                   ``lander_config`` (``config.loader.to_dict`` of the
                   LanderConfig), ``meta`` (free: daemon config, versions).
    ``sample``     a landing-core input: ``type`` one of AttitudeSample,
                   ImuSample, VehicleNavSample, TargetGpsSample, BaroSample,
                   RangeSample; ``data`` its fields (see encoding below).
    ``detection``  a camera result handed to ``on_frame_detections``:
                   ``type`` PadObservation | FrameMiss, ``data``.
    ``command``    ``cmd`` "start" | "abort", ``arg_t`` (the time passed to
                   the core), ``reason`` (abort), ``result`` ([ok, reason] for start).
    ``setpoint``   one ``Lander.step(arg_t)`` call and its answer ``data`` (a Setpoint).
    ``state``      ``phase`` and ``status`` (``Lander.status()``: live
                   estimator / controller figures), every few steps.
    ``event``      free-form daemon event: ``name`` plus any fields (mode
                   change, link loss, GCS command, phase transition).
    ``footer``     last line on a clean close: counters.

    Encoding of ``data``: floats as JSON numbers (Python's repr round-trips
    exactly), ``numpy`` arrays as lists, rotations as ``{"quat": [x, y, z, w]}``
    (scalar last, frame convention of the field: ``R_e_q`` rotates Q into E),
    ``Phase`` as its name, ``None`` as null.

Durability: both files are flushed to the OS at least every
``flush_interval_s`` (default 0.5 s), by the next write after the interval and
by a small background flusher thread, so a crash (even SIGKILL) loses at most
that much.  ``fsync=True`` additionally survives power loss, at a cost on SD
cards.

A full disk (or any write error) never reaches the caller: the first failed
write logs one warning naming the record and the error, and the record stops
there (what was written stays readable: the readers stop at a torn frame or
line); the landing goes on.

Rotation: :func:`prune_records` deletes the oldest ``landing-*`` records of a
directory beyond a total size and a count (the daemon runs it in a thread
each time it starts a record: ``record_max_mb``, ``record_max_count``).

Use from the daemon: one record per landing core instance (the filters'
state depends on everything the core was fed, so a replay needs the record to
start when the core is created).  Wrap the core with :class:`RecordingLander`
and it records every input, command and setpoint itself; hand every decoded
incoming message to :meth:`FlightRecorder.mavlink_in` and every frame sent to
:meth:`FlightRecorder.mavlink_out`.
"""

from __future__ import annotations

import dataclasses
import enum
import json
import logging
import os
import re
import shutil
import struct
import threading
import time
from pathlib import Path
from typing import Any, Callable, Iterator

import numpy as np
from scipy.spatial.transform import Rotation

from companion.mavlink_codec import MavCodec, MAVLinkMessage, frame_crc_ok, frame_length
from estimation import measurements as meas

log = logging.getLogger("precland.record")

SCHEMA_VERSION = 1
TLOG_NAME = "flight.tlog"
EVENTS_NAME = "events.jsonl"

# Landing-core input types and the Lander method each one is fed to.
SAMPLE_METHODS: dict[str, str] = {
    "AttitudeSample": "on_attitude",
    "ImuSample": "on_imu",
    "VehicleNavSample": "on_nav",
    "TargetGpsSample": "on_target_gps",
    "BaroSample": "on_baro",
    "RangeSample": "on_range",
    "LandedStateSample": "on_landed_state",
}
DETECTION_TYPES = ("PadObservation", "FrameMiss")
_TYPES: dict[str, type] = {
    name: getattr(meas, name) for name in (*SAMPLE_METHODS, *DETECTION_TYPES, "Setpoint")
}


# ------------------------------------------------------------------ encoding
def _enc(v: Any) -> Any:
    if isinstance(v, Rotation):
        return {"quat": [float(x) for x in v.as_quat()]}
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, enum.Enum):
        return v.value
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, dict):
        return {str(k): _enc(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_enc(x) for x in v]
    return v


def encode(obj: Any) -> dict[str, Any]:
    """A measurement / Setpoint dataclass -> JSON-able dict (see module doc)."""
    return {f.name: _enc(getattr(obj, f.name)) for f in dataclasses.fields(obj)}


def decode(type_name: str, data: dict[str, Any]) -> Any:
    """Inverse of :func:`encode` for the types in ``SAMPLE_METHODS``, detections and Setpoint."""
    cls = _TYPES.get(type_name)
    if cls is None:
        raise ValueError(f"unknown record type {type_name!r}")
    kwargs: dict[str, Any] = {}
    names = {f.name for f in dataclasses.fields(cls)}
    for k, v in data.items():
        if k not in names:
            continue  # a newer writer's extra field: ignore, do not fail a replay
        if isinstance(v, dict) and set(v) == {"quat"}:
            v = Rotation.from_quat(v["quat"])
        elif k == "phase":
            v = meas.Phase(v)
        elif isinstance(v, list):
            v = np.asarray(v, dtype=float)
        kwargs[k] = v
    return cls(**kwargs)


def _json_default(v: Any) -> Any:
    out = _enc(v)
    if out is v:
        return repr(v)  # never fail a write over an odd value in free-form fields
    return out


# Frame splitting is the codec's (one checksum implementation).
_one_frame_length = frame_length
_crc_ok = frame_crc_ok


# ------------------------------------------------------------------ recorder
class FlightRecorder:
    """Writes one flight record (``flight.tlog`` + ``events.jsonl``) into ``directory``."""

    def __init__(
        self,
        directory: str | Path,
        *,
        t_s: float,
        autopilot: str = "px4",
        lander_config: Any = None,
        meta: dict[str, Any] | None = None,
        mono_to_unix_s: float | None = None,
        flush_interval_s: float = 0.5,
        fsync: bool = False,
        auto_flush: bool = True,
        state_every: int = 5,
    ) -> None:
        self.directory = Path(directory)
        self.directory.mkdir(parents=True, exist_ok=True)
        # tlog stamps are UNIX time; the daemon's clock is monotonic: one fixed offset per record
        self.mono_to_unix_s = time.time() - t_s if mono_to_unix_s is None else mono_to_unix_s
        self.flush_interval_s = float(flush_interval_s)
        self.fsync = fsync
        self.state_every = max(1, int(state_every))
        self.counts = {"in": 0, "out": 0, "events": 0, "write_errors": 0, "garbage_datagrams": 0}
        self._lock = threading.Lock()
        self._tlog = open(self.directory / TLOG_NAME, "wb")
        self._events = open(self.directory / EVENTS_NAME, "w", encoding="utf-8")
        self._last_flush_s = t_s
        self._steps = 0
        self._closed = False
        self._failed = False  # a write failed (disk full ...): warned once, nothing more is written
        self._splitter: MavCodec | None = None
        from config.loader import to_dict

        cfg = to_dict(lander_config) if dataclasses.is_dataclass(lander_config) else lander_config
        self._write_event(
            {
                "kind": "header",
                "t": t_s,
                "v": SCHEMA_VERSION,
                "unix_s": t_s + self.mono_to_unix_s,
                "mono_to_unix_s": self.mono_to_unix_s,
                "autopilot": autopilot,
                "lander_config": cfg,
                "meta": meta or {},
            }
        )
        self.flush()
        self._stop = threading.Event()
        self._flusher: threading.Thread | None = None
        if auto_flush:
            self._flusher = threading.Thread(target=self._flush_loop, name="flight-record-flush", daemon=True)
            self._flusher.start()

    @classmethod
    def create(cls, record_dir: str | Path, *, t_s: float, **kw: Any) -> "FlightRecorder":
        """A new record under ``record_dir`` named ``landing-<sequence>-<UTC stamp>`` (never reuses one).

        The sequence number (one more than the highest in the directory) orders the records, not the
        stamp: a wall clock stepped backwards (no RTC on a Pi before NTP, an operator's ``date``) must
        not make the newest record look the oldest to :func:`prune_records`.  The stamp is for people.
        """
        base = Path(record_dir)
        base.mkdir(parents=True, exist_ok=True)
        stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
        seq = 1 + max((_record_key(d)[1] for d in list_records(base)), default=0)
        for i in range(1000):
            d = base / f"landing-{seq + i:06d}-{stamp}"
            try:
                d.mkdir()
                return cls(d, t_s=t_s, **kw)
            except FileExistsError:
                continue
        raise RuntimeError(f"{base}: cannot create a new record directory")

    # ------------------------------------------------------------- mavlink
    def mavlink_in(self, t_s: float, msg: MAVLinkMessage | bytes) -> None:
        """What was received: a decoded message (its original bytes, signature included) or a
        raw datagram (split into frames; garbage is counted in ``counts`` and left out)."""
        self._tlog_write(t_s, msg)
        self.counts["in"] += 1

    def mavlink_out(self, t_s: float, frame: MAVLinkMessage | bytes) -> None:
        """What was sent: encoded bytes (one or more frames) or the message."""
        self._tlog_write(t_s, frame)
        self.counts["out"] += 1

    def _tlog_write(self, t_s: float, msg: MAVLinkMessage | bytes) -> None:
        if isinstance(msg, (bytes, bytearray, memoryview)):
            frames = self._frames_of(bytes(msg))
        else:
            frames = [bytes(msg.get_msgbuf() or b"")]
        usec = max(0, int(round((t_s + self.mono_to_unix_s) * 1e6)))
        stamp = struct.pack(">Q", usec)
        with self._lock:
            if self._closed or self._failed:
                return
            try:
                for raw in frames:
                    if raw:
                        self._tlog.write(stamp + raw)
            except (OSError, ValueError) as err:
                self._write_failed(err)
        self._maybe_flush(t_s)

    def _frames_of(self, data: bytes) -> list[bytes]:
        """Whole MAVLink frames in a datagram, so the tlog stays one stamp + one frame per record.

        The common case (exactly one frame, CRC good: 2-3 us) is written as
        is; anything else (several frames, garbage around them, a torn or
        mutated frame) goes through a private parser and only intact frames
        are logged, the rest counted: a stray or corrupt frame in a tlog
        makes readers such as mavutil lose the records after it.
        """
        if _one_frame_length(data) == len(data) and _crc_ok(data):
            return [data]
        if self._splitter is None:
            self._splitter = MavCodec(0, 0)
        msgs = self._splitter.decode_datagram(data)
        out = [bytes(m.get_msgbuf()) for m in msgs]
        if sum(len(f) for f in out) != len(data):
            self.counts["garbage_datagrams"] += 1
        return out

    # ------------------------------------------------------------- events
    def sample(self, t_s: float, s: Any) -> None:
        self.event_raw({"kind": "sample", "t": t_s, "type": type(s).__name__, "data": encode(s)})

    def detection(self, t_s: float, obs: Any) -> None:
        self.event_raw({"kind": "detection", "t": t_s, "type": type(obs).__name__, "data": encode(obs)})

    def command(self, t_s: float, cmd: str, arg_t: float, *, reason: str = "", result: Any = None) -> None:
        rec: dict[str, Any] = {"kind": "command", "t": t_s, "cmd": cmd, "arg_t": arg_t, "reason": reason}
        if result is not None:
            rec["result"] = list(result)
        self.event_raw(rec)

    def setpoint(self, t_s: float, arg_t: float, sp: Any) -> None:
        self.event_raw({"kind": "setpoint", "t": t_s, "arg_t": arg_t, "data": encode(sp)})

    def state(self, t_s: float, phase: Any, status: dict[str, Any]) -> None:
        self.event_raw({"kind": "state", "t": t_s, "phase": _enc(phase), "status": status})

    def event(self, t_s: float, name: str, **fields: Any) -> None:
        """A free-form daemon event (mode change, GCS command, link lost ...)."""
        self.event_raw({"kind": "event", "t": t_s, "name": name, **fields})

    def event_raw(self, rec: dict[str, Any]) -> None:
        self._write_event(rec)
        self._maybe_flush(float(rec.get("t", 0.0)))

    def _write_event(self, rec: dict[str, Any]) -> None:
        line = json.dumps(rec, default=_json_default, separators=(",", ":")) + "\n"
        with self._lock:
            if self._closed or self._failed:
                return
            try:
                self._events.write(line)
            except (OSError, ValueError) as err:
                self._write_failed(err)
                return
        self.counts["events"] += 1

    def _write_failed(self, err: Exception) -> None:
        """First write error of this record (called with the lock held): one warning, then stop writing."""
        self.counts["write_errors"] += 1
        if self._failed:
            return
        self._failed = True
        why = getattr(err, "strerror", None) or str(err)
        log.warning("flight record %s: write failed (%s); this record stops here, the landing goes on",
                    self.directory, why)

    @property
    def failed(self) -> bool:
        """True once a write failed (the record is cut short there)."""
        return self._failed

    # ------------------------------------------------------------- durability
    def _maybe_flush(self, t_s: float) -> None:
        if t_s - self._last_flush_s >= self.flush_interval_s:
            self._last_flush_s = t_s
            self.flush()

    def tick(self, t_s: float) -> None:
        """Call from a periodic task: flushes if the interval has passed (cheap otherwise)."""
        self._maybe_flush(t_s)

    def flush(self) -> None:
        with self._lock:
            if self._closed or self._failed:
                return
            try:
                self._tlog.flush()
                self._events.flush()
                if self.fsync:
                    os.fsync(self._tlog.fileno())
                    os.fsync(self._events.fileno())
            except (OSError, ValueError) as err:
                self._write_failed(err)

    def _flush_loop(self) -> None:
        # Safety net: the event loop may hang or stop writing; the data written so far
        # still reaches the OS within one interval.
        while not self._stop.wait(self.flush_interval_s / 2):
            self.flush()

    def close(self, t_s: float | None = None, keep: bool = True) -> None:
        """Footer, flush, close.  ``keep=False`` deletes the record (a session without a landing)."""
        if self._closed:
            return
        self._write_event({"kind": "footer", "t": t_s if t_s is not None else self._last_flush_s, **self.counts})
        self.flush()
        self._stop.set()
        if self._flusher is not None:
            self._flusher.join(timeout=2.0)
        with self._lock:
            self._closed = True
            for f in (self._tlog, self._events):
                try:
                    f.close()
                except (OSError, ValueError) as err:  # close flushes what is buffered: the disk may be full
                    self._write_failed(err)
        if not keep:
            for name in (TLOG_NAME, EVENTS_NAME):
                try:
                    (self.directory / name).unlink()
                except OSError:
                    pass
            try:
                self.directory.rmdir()
            except OSError:
                pass

    def __enter__(self) -> "FlightRecorder":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


class RecordingLander:
    """The landing core with every input, command and setpoint written to a record.

    Drop-in for ``guidance.lander.Lander`` (same methods; anything else is
    forwarded).  Queries (``attitude_at``, ``predict_p_rel_q0``, ``can_start``,
    ``status``) are not recorded: they must not change the core's state.
    ``clock`` gives the record time ``t`` of each line (the daemon's monotonic
    clock).
    """

    def __init__(self, lander: Any, recorder: FlightRecorder, clock: Callable[[], float] = time.monotonic) -> None:
        self._lander = lander
        self._rec = recorder
        self._clock = clock
        self._steps = 0

    def __getattr__(self, name: str) -> Any:
        return getattr(self._lander, name)

    @property
    def inner(self) -> Any:
        return self._lander

    def _sample(self, method: str, s: Any) -> None:
        self._rec.sample(self._clock(), s)
        getattr(self._lander, method)(s)

    def on_attitude(self, s: Any) -> None:
        self._sample("on_attitude", s)

    def on_imu(self, s: Any) -> None:
        self._sample("on_imu", s)

    def on_nav(self, s: Any) -> None:
        self._sample("on_nav", s)

    def on_target_gps(self, s: Any) -> None:
        self._sample("on_target_gps", s)

    def on_baro(self, s: Any) -> None:
        self._sample("on_baro", s)

    def on_range(self, s: Any) -> None:
        self._sample("on_range", s)

    def on_landed_state(self, s: Any) -> None:
        self._sample("on_landed_state", s)

    def on_frame_detections(self, obs: Any) -> None:
        self._rec.detection(self._clock(), obs)
        self._lander.on_frame_detections(obs)

    def start(self, t_s: float) -> tuple[bool, str]:
        res = self._lander.start(t_s)
        self._rec.command(self._clock(), "start", t_s, result=res)
        return res

    def abort(self, t_s: float, reason: str) -> None:
        self._rec.command(self._clock(), "abort", t_s, reason=reason)
        self._lander.abort(t_s, reason)

    def step(self, t_s: float) -> Any:
        sp = self._lander.step(t_s)
        now = self._clock()
        self._rec.setpoint(now, t_s, sp)
        self._steps += 1
        if self._steps % self._rec.state_every == 1 or self._rec.state_every == 1:
            try:
                status = self._lander.status()
            except Exception as err:  # noqa: BLE001 - a status bug must not stop the control loop
                status = {"status_error": repr(err)}
            self._rec.state(now, getattr(self._lander, "phase", None), status)
        return sp


# ------------------------------------------------------------------ rotation
# landing-<6-digit sequence>-<UTC stamp>; records written before the sequence number existed are
# landing-<UTC stamp>[-N] and count as older than every numbered one
_RECORD_NAME = re.compile(r"^landing-(?:(\d{6,})-)?(\d{8}T\d{6}Z)(?:-(\d+))?$")


def _record_key(d: Path) -> tuple[int, int, str, int]:
    """Sort key, oldest first: numbered after unnumbered, then by number; unnumbered by stamp."""
    m = _RECORD_NAME.match(d.name)
    assert m is not None
    seq = m.group(1)
    return (1 if seq else 0, int(seq or 0), m.group(2), int(m.group(3) or 0))


def list_records(record_dir: str | Path) -> list[Path]:
    """The ``landing-*`` records of a directory, oldest first by sequence number (older, unnumbered
    ``landing-<UTC stamp>[-N]`` records before them, by stamp); nothing else there counts."""
    base = Path(record_dir)
    try:
        entries = list(base.iterdir())
    except OSError:
        return []
    found = [d for d in entries if _RECORD_NAME.match(d.name) and d.is_dir() and not d.is_symlink()]
    return sorted(found, key=_record_key)


def _size_bytes(d: Path) -> int:
    total = 0
    for root, _dirs, files in os.walk(d):
        for name in files:
            try:
                total += os.lstat(os.path.join(root, name)).st_size
            except OSError:
                pass
    return total


def prune_records(record_dir: str | Path, *, max_total_bytes: int, max_count: int,
                  keep: tuple[Path, ...] = ()) -> list[Path]:
    """Delete the oldest records until at most ``max_count`` remain and they total at most
    ``max_total_bytes``; never one in ``keep`` (the record being written).  Returns what was deleted.

    Only ``landing-*`` directories are touched; an error deleting one is logged and skipped.
    """
    keep_set = {Path(k).resolve() for k in keep}
    recs = list_records(record_dir)
    sizes = {d: _size_bytes(d) for d in recs}
    count, total = len(recs), sum(sizes.values())
    deleted: list[Path] = []
    for d in recs:  # oldest first
        if count <= max_count and total <= max_total_bytes:
            break
        if d.resolve() in keep_set:
            continue
        try:
            shutil.rmtree(d)
        except OSError as err:
            log.warning("flight records: cannot delete old record %s (%s)", d, err.strerror or err)
            continue
        deleted.append(d)
        count -= 1
        total -= sizes[d]
    if deleted:
        log.info("flight records: deleted %d oldest record(s) in %s (limits %d records, %.0f MB)",
                 len(deleted), record_dir, max_count, max_total_bytes / 1e6)
    return deleted


# ------------------------------------------------------------------ reading
def read_events(path: str | Path) -> Iterator[dict[str, Any]]:
    """Records of an ``events.jsonl`` (or a record directory); a torn last line (crash) is skipped."""
    p = Path(path)
    if p.is_dir():
        p = p / EVENTS_NAME
    with open(p, encoding="utf-8", errors="replace") as f:
        for line in f:
            if not line.endswith("\n"):
                return  # the process died mid-line
            try:
                yield json.loads(line)
            except json.JSONDecodeError:
                continue


def read_tlog(path: str | Path) -> list[tuple[float, MAVLinkMessage]]:
    """(UNIX time s, message) for every intact frame of a tlog (or a record directory).

    Own reader on the shared codec, no signature check (the record is ours):
    it stops cleanly at a frame torn by a crash.
    """
    p = Path(path)
    if p.is_dir():
        p = p / TLOG_NAME
    data = p.read_bytes()
    codec = MavCodec(0, 0)
    out: list[tuple[float, MAVLinkMessage]] = []
    i = 0
    while i + 8 < len(data):
        (usec,) = struct.unpack_from(">Q", data, i)
        j = i + 8
        n = _one_frame_length(data[j : j + 3])
        if n == 0:
            break  # not a tlog frame boundary: corrupt beyond here
        frame = data[j : j + n]
        if len(frame) < n:
            break
        for m in codec.decode_datagram(frame):
            out.append((usec / 1e6, m))
        i = j + n
    return out
