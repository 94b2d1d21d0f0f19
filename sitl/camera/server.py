"""Camera frame server: streams rendered frames to the companion over TCP (docs/camera-protocol.md).

One length-prefixed message per frame: a 32-byte little-endian header
(magic ``PLCM``, version, header length, frame id, capture time in autopilot
boot microseconds, width, height, encoding, payload length) followed by the
raw 8-bit grey pixels.  No pose, ever.  The reader lives in
``vision/sources.py`` (sitl and vision may not import each other, so the
header layout is written out in both and tested against each other).

Each client has a small queue; a slow client loses its oldest frames (counted
in ``dropped``) rather than stalling the simulator.
"""

from __future__ import annotations

import collections
import socket
import struct
import threading

import numpy as np

MAGIC = b"PLCM"
VERSION = 1
HEADER = struct.Struct("<4sHHIQHHB3xI")  # 32 bytes
ENC_GREY8 = 1
assert HEADER.size == 32


def encode_frame(frame_id: int, t_capture_boot_us: int, image: np.ndarray) -> bytes:
    """One protocol message (header + payload) for an HxW uint8 image."""
    if image.dtype != np.uint8 or image.ndim != 2:
        raise ValueError("encode_frame: expected a 2-D uint8 (8-bit grey) image")
    h, w = image.shape
    if not (0 < w < 65536 and 0 < h < 65536):
        raise ValueError("encode_frame: width and height must be in 1..65535")
    payload = np.ascontiguousarray(image).tobytes()
    head = HEADER.pack(MAGIC, VERSION, HEADER.size, int(frame_id) & 0xFFFFFFFF,
                       max(0, int(t_capture_boot_us)), w, h, ENC_GREY8, len(payload))
    return head + payload


class _Client:
    def __init__(self, sock: socket.socket, addr: tuple, depth: int) -> None:
        self.sock = sock
        self.addr = addr
        self.queue: collections.deque[bytes] = collections.deque(maxlen=depth)
        self.cond = threading.Condition()
        self.alive = True
        self.sent = 0
        self.dropped = 0


class FrameServer:
    """TCP server on ``host:port`` (port 0 = pick a free one; see ``.port``)."""

    def __init__(self, host: str = "127.0.0.1", port: int = 5600, queue_depth: int = 2) -> None:
        self._lsock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._lsock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._lsock.bind((host, port))
        self._lsock.listen(4)
        self._lsock.settimeout(0.2)
        self.host, self.port = self._lsock.getsockname()[:2]
        self._depth = queue_depth
        self._clients: list[_Client] = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self.published = 0
        self._accept_thread = threading.Thread(target=self._accept_loop, name="camera-accept", daemon=True)
        self._accept_thread.start()

    @property
    def n_clients(self) -> int:
        with self._lock:
            return sum(1 for c in self._clients if c.alive)

    @property
    def dropped(self) -> int:
        with self._lock:
            return sum(c.dropped for c in self._clients)

    def publish(self, frame_id: int, t_capture_boot_us: int, image: np.ndarray) -> None:
        """Queue one frame for every connected client (non-blocking)."""
        msg = encode_frame(frame_id, t_capture_boot_us, image)
        self.published += 1
        with self._lock:
            clients = [c for c in self._clients if c.alive]
        for c in clients:
            with c.cond:
                if len(c.queue) == c.queue.maxlen:
                    c.dropped += 1
                c.queue.append(msg)
                c.cond.notify()

    def _accept_loop(self) -> None:
        while not self._stop.is_set():
            try:
                sock, addr = self._lsock.accept()
            except socket.timeout:
                continue
            except OSError:
                break
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            c = _Client(sock, addr, self._depth)
            with self._lock:
                self._clients = [x for x in self._clients if x.alive] + [c]
            threading.Thread(target=self._send_loop, args=(c,), name="camera-send", daemon=True).start()

    def _send_loop(self, c: _Client) -> None:
        try:
            while not self._stop.is_set():
                with c.cond:
                    while not c.queue and not self._stop.is_set():
                        c.cond.wait(0.2)
                    if self._stop.is_set():
                        break
                    msg = c.queue.popleft()
                c.sock.sendall(msg)
                c.sent += 1
        except OSError:
            pass
        finally:
            c.alive = False
            try:
                c.sock.close()
            except OSError:
                pass

    def close(self) -> None:
        self._stop.set()
        try:
            self._lsock.close()
        except OSError:
            pass
        with self._lock:
            clients = list(self._clients)
        for c in clients:
            with c.cond:
                c.cond.notify_all()
            try:
                c.sock.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
        self._accept_thread.join(timeout=1.0)

    def __enter__(self) -> "FrameServer":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
