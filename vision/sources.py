"""Camera sources behind one Protocol; every frame stamped with its capture time (4.13).

This module does IO (sockets, devices) and is the only such module in
``vision``; the tracker itself stays sans-IO.  Times are the companion's
monotonic clock (``clock`` is injected so tests and the lockstep harness can
drive it).

- :class:`SitlSocketSource`: reads the sitl camera protocol
  (docs/camera-protocol.md) over TCP; the capture time arrives in autopilot
  boot microseconds and is mapped to the companion clock by the caller's
  TIMESYNC mapping (``boot_us_to_companion_s``).
- :class:`VideoCaptureSource`: OpenCV VideoCapture on a V4L2 device
  (``/dev/video0`` or an index), a GStreamer pipeline string (contains
  ``!``) or a video file.  Capture time = the driver's timestamp where the
  backend gives one on the monotonic clock (V4L2), else the arrival time,
  minus a calibrated fixed delay ``fixed_delay_s`` (Delta t_camera of 4.13).

Bad input never raises out of :meth:`read`: frames of the wrong size or type,
frames stamped in the future, or frames whose time cannot be mapped are
dropped and counted in ``stats``.  Only opening a source that cannot exist
(missing device, unparseable pipeline) raises :class:`CameraSourceError` at
start-up, with a message naming the source.
"""

from __future__ import annotations

import math
import os
import socket
import struct
import time
from dataclasses import dataclass
from typing import Callable, Protocol

import cv2
import numpy as np

from .tracker import Frame

MAGIC = b"PLCM"
VERSION = 1
HEADER = struct.Struct("<4sHHIQHHB3xI")  # must match sitl/camera/server.py (tested)
ENC_GREY8 = 1
FUTURE_TOLERANCE_S = 0.002


class CameraSourceError(RuntimeError):
    """A camera source cannot be opened; the message names it."""


@dataclass
class SourceStats:
    frames: int = 0
    dropped_bad_size: int = 0
    dropped_future: int = 0
    dropped_unmapped_time: int = 0
    protocol_errors: int = 0
    read_failures: int = 0
    reconnects: int = 0


class CameraSource(Protocol):
    stats: SourceStats

    def read(self, timeout_s: float = 1.0) -> Frame | None:
        """The next frame, or None (timeout, end of stream, or a dropped frame)."""
        ...

    def close(self) -> None: ...


def _check_time(t: float, now: float, stats: SourceStats) -> bool:
    if not math.isfinite(t):
        stats.dropped_unmapped_time += 1
        return False
    if t > now + FUTURE_TOLERANCE_S:
        stats.dropped_future += 1
        return False
    return True


class SitlSocketSource:
    """Client of the sitl camera server."""

    def __init__(
        self,
        host: str,
        port: int,
        boot_us_to_companion_s: Callable[[int], float | None],
        clock: Callable[[], float] = time.monotonic,
        expected_size: tuple[int, int] | None = None,
        connect_timeout_s: float = 2.0,
    ) -> None:
        self.host, self.port = host, port
        self._map = boot_us_to_companion_s
        self._clock = clock
        self.expected_size = expected_size  # (width, height)
        self._timeout = connect_timeout_s
        self._sock: socket.socket | None = None
        self._buf = bytearray()
        self.stats = SourceStats()
        self._connect(first=True)

    def _connect(self, first: bool = False) -> bool:
        try:
            self._sock = socket.create_connection((self.host, self.port), timeout=self._timeout)
            self._sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self._buf.clear()
            if not first:
                self.stats.reconnects += 1
            return True
        except OSError as err:
            self._sock = None
            if first:
                raise CameraSourceError(f"camera: cannot connect to sitl camera at {self.host}:{self.port} ({err})") from None
            return False

    def _recv_exact(self, n: int, deadline: float) -> bytes | None:
        assert self._sock is not None
        while len(self._buf) < n:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return None
            self._sock.settimeout(remaining)
            try:
                chunk = self._sock.recv(max(65536, n - len(self._buf)))
            except socket.timeout:
                return None
            if not chunk:
                raise ConnectionError("camera server closed the connection")
            self._buf += chunk
        out = bytes(self._buf[:n])
        del self._buf[:n]
        return out

    def read(self, timeout_s: float = 1.0) -> Frame | None:
        if self._sock is None and not self._connect():
            return None
        deadline = time.monotonic() + timeout_s
        try:
            head = self._recv_exact(HEADER.size, deadline)
            if head is None:
                return None
            magic, version, hlen, fid, t_us, w, h, enc, plen = HEADER.unpack(head)
            if magic != MAGIC or hlen < HEADER.size:
                raise ValueError(f"bad magic {magic!r} / header length {hlen}: stream out of sync")
            if version != VERSION:
                raise ValueError(f"unsupported camera protocol version {version} (this client speaks {VERSION})")
            if hlen > HEADER.size and self._recv_exact(hlen - HEADER.size, deadline + 1.0) is None:
                raise ValueError("truncated header extension")
            payload = self._recv_exact(plen, deadline + 1.0)
            if payload is None:
                raise ValueError("truncated frame payload")
        except (ValueError, ConnectionError, OSError):
            self.stats.protocol_errors += 1
            self._drop_connection()
            return None
        if enc != ENC_GREY8 or plen != w * h or (self.expected_size is not None and (w, h) != tuple(self.expected_size)):
            self.stats.dropped_bad_size += 1
            return None
        try:
            t = self._map(int(t_us))
        except Exception:  # noqa: BLE001 - the caller's clock mapping must not crash the reader
            t = None
        if t is None or not _check_time(float(t), self._clock(), self.stats):
            if t is None:
                self.stats.dropped_unmapped_time += 1
            return None
        img = np.frombuffer(payload, dtype=np.uint8).reshape(h, w)
        self.stats.frames += 1
        return Frame(frame_id=int(fid), t_capture_s=float(t), image=img)

    def _drop_connection(self) -> None:
        if self._sock is not None:
            try:
                self._sock.close()
            except OSError:
                pass
        self._sock = None

    def close(self) -> None:
        self._drop_connection()


class VideoCaptureSource:
    """OpenCV VideoCapture: V4L2 device, GStreamer pipeline, or video file."""

    def __init__(
        self,
        uri: str | int,
        clock: Callable[[], float] = time.monotonic,
        fixed_delay_s: float = 0.0,
        expected_size: tuple[int, int] | None = None,
    ) -> None:
        self.uri = uri
        self._clock = clock
        self.fixed_delay_s = float(fixed_delay_s)
        self.expected_size = expected_size
        self.stats = SourceStats()
        self.kind = self._kind(uri)
        self._frame_id = 0
        self.eof = False
        if self.kind == "v4l2":
            dev = uri if isinstance(uri, int) else str(uri)
            if isinstance(dev, str) and not _exists(dev):
                raise CameraSourceError(f"camera: device {dev} does not exist")
            self._cap = cv2.VideoCapture(dev, cv2.CAP_V4L2)
        elif self.kind == "gstreamer":
            if not _has_gstreamer():
                raise CameraSourceError("camera: this OpenCV build has no GStreamer support; cannot open pipeline "
                                        f"{uri!r}")
            self._cap = cv2.VideoCapture(str(uri), cv2.CAP_GSTREAMER)
        else:
            if not _exists(str(uri)):
                raise CameraSourceError(f"camera: video file {uri} does not exist")
            self._cap = cv2.VideoCapture(str(uri))
        if not self._cap.isOpened():
            raise CameraSourceError(f"camera: cannot open {self.kind} source {uri!r}")

    @staticmethod
    def _kind(uri: str | int) -> str:
        if isinstance(uri, int) or str(uri).startswith("/dev/video") or str(uri).isdigit():
            return "v4l2"
        if "!" in str(uri):
            return "gstreamer"
        return "file"

    def read(self, timeout_s: float = 1.0) -> Frame | None:
        try:
            ok, img = self._cap.read()
        except cv2.error:
            ok, img = False, None
        arrival = self._clock()
        if not ok or img is None:
            self.stats.read_failures += 1
            if self.kind == "file":
                self.eof = True
            return None
        try:
            if img.ndim == 3 and img.shape[2] == 1:
                img = img[:, :, 0]
            elif img.ndim == 3:
                img = cv2.cvtColor(img, cv2.COLOR_BGRA2GRAY if img.shape[2] == 4 else cv2.COLOR_BGR2GRAY)
        except cv2.error:
            img = None
        if img is None or img.ndim != 2 or img.dtype != np.uint8:
            self.stats.dropped_bad_size += 1
            return None
        if self.expected_size is not None and (img.shape[1], img.shape[0]) != tuple(self.expected_size):
            self.stats.dropped_bad_size += 1
            return None
        t = arrival
        if self.kind == "v4l2":
            # OpenCV's V4L2 backend reports the driver's buffer timestamp (CLOCK_MONOTONIC) in ms
            ts = self._cap.get(cv2.CAP_PROP_POS_MSEC) / 1000.0
            if math.isfinite(ts) and abs(ts - arrival) < 1.0:
                t = ts
        t -= self.fixed_delay_s  # (4.13): t_capture = t - Delta t_camera
        if not _check_time(t, arrival, self.stats):
            return None
        self._frame_id += 1
        self.stats.frames += 1
        return Frame(frame_id=self._frame_id, t_capture_s=t, image=np.ascontiguousarray(img))

    def close(self) -> None:
        self._cap.release()


def _exists(path: str) -> bool:
    return os.path.exists(path)


def _has_gstreamer() -> bool:
    for line in cv2.getBuildInformation().splitlines():
        if line.strip().startswith("GStreamer:"):
            return "YES" in line
    return False
