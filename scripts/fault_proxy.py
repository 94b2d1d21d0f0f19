"""Fault-injecting proxies for ``scripts/faults.py``: a UDP proxy between sitl's offboard link and
the daemon, and a frame-aware TCP proxy for sitl's camera stream.

Both run in their own threads, take every random decision from a seeded ``numpy.random.Generator``
and count what they did (``stats``), so a case's table row can say how many datagrams were lost,
duplicated, corrupted or injected.  Faults are switched on and off by the driver
(``arm(t)`` at the landing's start, ``trigger(t)`` when the descent begins); the proxy never
looks at the simulator's ground truth, only at the bytes it forwards.

UDP topology (one world on loopback)::

    sitl api link --(to listen_port)--> [proxy A] --(socket B)--> daemon udpin:daemon_port
    sitl (sitl_port) <---------------- [proxy A] <--(socket B)--- daemon replies

The daemon adopts socket B as its peer, sitl sends to ``listen_port``: neither knows the proxy.
"""

from __future__ import annotations

import heapq
import math
import os
import select
import socket
import threading
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

MAVLINK2_MAGIC = 0xFD
FIFO_PRIORITY: int | None = None  # set by scripts/faults.py: the proxies' threads run SCHED_FIFO at it


def _thread_priority() -> None:
    """The calling thread (Linux: sched_setscheduler(0) is per thread) at the worlds' priority: a
    starved proxy would queue the link and be measured as a fault of the daemon."""
    if FIFO_PRIORITY is not None:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(FIFO_PRIORITY))
        except OSError:
            pass
HEARTBEAT_ID = 0
GLOBAL_POSITION_INT_ID = 33


@dataclass(frozen=True)
class LinkFault:
    """What the UDP proxy does.  ``*_armed`` faults act from ``arm()`` (the landing's start) to the
    end; ``*_triggered`` ones from ``trigger()`` (the descent) for ``for_s`` seconds."""

    loss: float = 0.0  # each datagram dropped with this probability, both ways (armed)
    dup: float = 0.0  # each datagram sent twice (armed)
    reorder: float = 0.0  # a datagram held back and sent after the next one of its direction (armed)
    delay_s: float = 0.0  # added one-way delay, both ways (armed) ...
    jitter_s: float = 0.0  # ... uniform +- this
    corrupt: float = 0.0  # a datagram with 1-3 random bytes changed (armed)
    burst_s: float = 0.0  # total loss both ways for this long (triggered)
    drop_msgid: int | None = None  # this message id from sitl dropped (triggered), e.g. HEARTBEAT
    drop_sysid: int | None = None  # ... only from this system (e.g. the target's GPS, system 2)
    for_s: float = math.inf  # how long a triggered drop / glitch lasts
    glitch_north_m: float = 0.0  # the target's GLOBAL_POSITION_INT moved north by this (triggered)
    fuzz_n: int = 0  # datagrams of random / mutated bytes injected into the daemon's port (armed)
    fuzz_rate_hz: float = 2000.0


@dataclass
class ProxyStats:
    forwarded: int = 0
    lost: int = 0
    duplicated: int = 0
    reordered: int = 0
    corrupted: int = 0
    dropped_msgid: int = 0
    glitched: int = 0
    fuzzed: int = 0


def mav2_ids(data: bytes) -> list[tuple[int, int]]:
    """(system id, message id) of each MAVLink 2 frame in a datagram (frames chained back to back)."""
    out = []
    i = 0
    while i + 12 <= len(data) and data[i] == MAVLINK2_MAGIC:
        plen, incompat = data[i + 1], data[i + 2]
        sysid = data[i + 5]
        msgid = data[i + 7] | (data[i + 8] << 8) | (data[i + 9] << 16)
        out.append((sysid, msgid))
        i += 12 + plen + (13 if incompat & 0x01 else 0)
    return out


class UdpFaultProxy:
    def __init__(self, listen_port: int, sitl_port: int, daemon_port: int, fault: LinkFault,
                 rng: np.random.Generator, host: str = "127.0.0.1") -> None:
        self.fault = fault
        self.rng = rng
        self.stats = ProxyStats()
        self.host = host
        self.sitl_addr = (host, sitl_port)
        self.daemon_addr = (host, daemon_port)
        self.a = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.a.bind((host, listen_port))
        self.b = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.b.bind((host, 0))
        self.t_armed: float | None = None
        self.t_triggered: float | None = None
        self._heap: list[tuple[float, int, int, bytes]] = []  # (due, seq, direction, data)
        self._seq = 0
        self._held: dict[int, bytes | None] = {0: None, 1: None}
        self._stop = threading.Event()
        self._threads = [threading.Thread(target=self._run, name="udp-proxy", daemon=True)]
        self._glitch_codec: Any = None

    # -- control
    def start(self) -> "UdpFaultProxy":
        for t in self._threads:
            t.start()
        return self

    def arm(self, t: float | None = None) -> None:
        self.t_armed = time.monotonic() if t is None else t
        if self.fault.fuzz_n > 0:
            th = threading.Thread(target=self._fuzz, name="udp-fuzz", daemon=True)
            self._threads.append(th)
            th.start()

    def trigger(self, t: float | None = None) -> None:
        self.t_triggered = time.monotonic() if t is None else t

    def stop(self) -> None:
        self._stop.set()
        for t in self._threads:
            t.join(2.0)
        self.a.close()
        self.b.close()

    # -- the forwarding thread
    def _armed(self) -> bool:
        return self.t_armed is not None

    def _in_trigger(self, now: float, length_s: float) -> bool:
        return self.t_triggered is not None and 0.0 <= now - self.t_triggered < length_s

    def _run(self) -> None:
        _thread_priority()
        while not self._stop.is_set():
            timeout = 0.05
            if self._heap:
                timeout = max(0.0, min(timeout, self._heap[0][0] - time.monotonic()))
            try:
                ready, _, _ = select.select([self.a, self.b], [], [], timeout)
            except (OSError, ValueError):
                return
            now = time.monotonic()
            for s in ready:
                try:
                    data, addr = s.recvfrom(65535)
                except OSError:
                    continue
                if s is self.a:
                    self._from(0, data, now)  # sitl -> daemon
                else:
                    self._from(1, data, now)  # daemon -> sitl
            self._flush(time.monotonic())

    def _from(self, direction: int, data: bytes, now: float) -> None:
        f = self.fault
        if self._in_trigger(now, f.burst_s):
            self.stats.lost += 1
            return
        if direction == 0 and f.drop_msgid is not None and self._in_trigger(now, f.for_s):
            ids = mav2_ids(data)
            if any(m == f.drop_msgid and (f.drop_sysid is None or s == f.drop_sysid) for s, m in ids):
                self.stats.dropped_msgid += 1
                return
        if direction == 0 and f.glitch_north_m and self._in_trigger(now, f.for_s):
            data = self._glitch(data)
        if self._armed():
            if f.loss and self.rng.random() < f.loss:
                self.stats.lost += 1
                return
            if f.corrupt and self.rng.random() < f.corrupt:
                b = bytearray(data)
                for _ in range(int(self.rng.integers(1, 4))):
                    b[int(self.rng.integers(0, len(b)))] = int(self.rng.integers(0, 256))
                data = bytes(b)
                self.stats.corrupted += 1
            copies = 2 if f.dup and self.rng.random() < f.dup else 1
            self.stats.duplicated += copies - 1
            if f.reorder:
                held = self._held[direction]
                if held is None and self.rng.random() < f.reorder:
                    self._held[direction] = data  # sent right after the next one
                    self.stats.reordered += 1
                    return
                if held is not None:
                    self._held[direction] = None
                    self._schedule(direction, data, now)
                    data = held
            for _ in range(copies):
                self._schedule(direction, data, now)
            return
        self._schedule(direction, data, now)

    def _schedule(self, direction: int, data: bytes, now: float) -> None:
        f = self.fault
        delay = 0.0
        if self._armed() and (f.delay_s or f.jitter_s):
            delay = max(0.0, f.delay_s + float(self.rng.uniform(-f.jitter_s, f.jitter_s)))
        self._seq += 1
        heapq.heappush(self._heap, (now + delay, self._seq, direction, data))

    def _flush(self, now: float) -> None:
        while self._heap and self._heap[0][0] <= now:
            _, _, direction, data = heapq.heappop(self._heap)
            try:
                if direction == 0:
                    self.b.sendto(data, self.daemon_addr)
                else:
                    self.a.sendto(data, self.sitl_addr)
                self.stats.forwarded += 1
            except OSError:
                pass

    def _glitch(self, data: bytes) -> bytes:
        """The target's GLOBAL_POSITION_INT moved north (re-encoded with a valid CRC, as its own system)."""
        if not any(m == GLOBAL_POSITION_INT_ID and s == (self.fault.drop_sysid or 2) for s, m in mav2_ids(data)):
            return data
        from companion.mavlink_codec import MavCodec

        dec = MavCodec(255, 0)
        msgs = dec.decode_datagram(data)
        out = b""
        for m in msgs:
            if m.get_msgId() == GLOBAL_POSITION_INT_ID and m.get_srcSystem() == (self.fault.drop_sysid or 2):
                m.lat = int(m.lat + self.fault.glitch_north_m / 111_320.0 * 1e7)
                out += MavCodec(m.get_srcSystem(), m.get_srcComponent()).encode(m)
                self.stats.glitched += 1
            else:
                out += bytes(m.get_msgbuf())
        return out or data

    def _fuzz(self) -> None:
        """Random datagrams and mutated copies of real frames into the daemon's port, from a socket of
        their own (a stranger on the network), at ``fuzz_rate_hz``."""
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            period = 1.0 / self.fault.fuzz_rate_hz
            t_next = time.monotonic()
            template = bytes([MAVLINK2_MAGIC, 9, 0, 0, 0, 1, 1, 0, 0, 0]) + bytes(9) + b"\x00\x00"
            for k in range(self.fault.fuzz_n):
                if self._stop.is_set():
                    return
                if k % 2:
                    data = self.rng.integers(0, 256, int(self.rng.integers(1, 300)), dtype=np.uint8).tobytes()
                else:  # a plausible MAVLink 2 frame (heartbeat-sized, from the autopilot's ids) with bytes mutated
                    b = bytearray(template)
                    for _ in range(int(self.rng.integers(1, 6))):
                        b[int(self.rng.integers(0, len(b)))] = int(self.rng.integers(0, 256))
                    data = bytes(b)
                try:
                    s.sendto(data, self.daemon_addr)
                    self.stats.fuzzed += 1
                except OSError:
                    pass
                t_next += period
                d = t_next - time.monotonic()
                if d > 0:
                    time.sleep(d)
        finally:
            s.close()


# ------------------------------------------------------------------ camera (TCP, frame-aware)
@dataclass(frozen=True)
class CameraFault:
    outage_s: float = 0.0  # no frames for this long (triggered)
    frozen_s: float = 0.0  # the last frame before the trigger re-sent in place of new ones, with fresh
    # frame ids and capture stamps (a driver stuck on one buffer) for this long (triggered)


@dataclass
class CameraStatsP:
    frames: int = 0
    withheld: int = 0
    frozen: int = 0


class CameraFaultProxy:
    """Between sitl's camera server (TCP) and the daemon: whole frames forwarded, withheld or replaced."""

    def __init__(self, listen_port: int, upstream_port: int, fault: CameraFault, host: str = "127.0.0.1") -> None:
        from vision.sources import HEADER

        self.header = HEADER
        self.fault = fault
        self.stats = CameraStatsP()
        self.up = (host, upstream_port)
        self.srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.srv.bind((host, listen_port))
        self.srv.listen(4)
        self.t_triggered: float | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._accept, name="camera-proxy", daemon=True)

    def start(self) -> "CameraFaultProxy":
        self._thread.start()
        return self

    def trigger(self, t: float | None = None) -> None:
        self.t_triggered = time.monotonic() if t is None else t

    def stop(self) -> None:
        self._stop.set()
        try:
            self.srv.close()
        except OSError:
            pass
        self._thread.join(2.0)

    def _accept(self) -> None:
        _thread_priority()
        self.srv.settimeout(0.2)
        while not self._stop.is_set():
            try:
                down, _ = self.srv.accept()
            except socket.timeout:
                continue
            except OSError:
                return
            threading.Thread(target=self._serve, args=(down,), daemon=True).start()

    def _serve(self, down: socket.socket) -> None:
        _thread_priority()
        H = self.header
        try:
            up = socket.create_connection(self.up, timeout=5.0)
        except OSError:
            down.close()
            return
        up.settimeout(1.0)
        buf = bytearray()
        last: tuple[bytes, bytes] | None = None  # (header, payload) of the last frame forwarded before the trigger
        try:
            while not self._stop.is_set():
                try:
                    chunk = up.recv(1 << 20)
                except socket.timeout:
                    continue
                if not chunk:
                    return
                buf += chunk
                while len(buf) >= H.size:
                    fields = H.unpack(bytes(buf[:H.size]))
                    hlen, plen = fields[2], fields[8]
                    from vision.sources import MAGIC

                    if fields[0] != MAGIC or hlen < H.size:  # not a frame header (stream out of sync): drop the connection,
                        return  # the daemon's source reconnects (an empty frame would loop here forever)
                    if len(buf) < hlen + plen:
                        break
                    head, payload = bytes(buf[:hlen]), bytes(buf[hlen:hlen + plen])
                    del buf[:hlen + plen]
                    self.stats.frames += 1
                    now = time.monotonic()
                    trig = self.t_triggered
                    if trig is not None and 0.0 <= now - trig < self.fault.outage_s:
                        self.stats.withheld += 1
                        continue
                    if trig is not None and 0.0 <= now - trig < self.fault.frozen_s and last is not None:
                        # the old image under this frame's id and stamp
                        f = list(H.unpack(head[:H.size]))
                        head = H.pack(*f) + head[H.size:]
                        payload = last[1]
                        self.stats.frozen += 1
                    elif trig is None or now - trig < 0.0:
                        last = (head, payload)
                    down.sendall(head + payload)
        except OSError:
            return
        finally:
            up.close()
            down.close()

