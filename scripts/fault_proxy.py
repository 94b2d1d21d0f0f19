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
NICE = -5  # ... or this nice without it: companion.procs.REALTIME_NICE (not imported: the fuzzer
#             processes import this module and need nothing of companion's)


def _thread_priority() -> None:
    """The calling thread (Linux: sched_setscheduler(0) is per thread) at the worlds' priority: a
    starved proxy would queue the link and be measured as a fault of the daemon."""
    if FIFO_PRIORITY is not None:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(FIFO_PRIORITY))
            return
        except OSError:
            pass  # not allowed here (no CAP_SYS_NICE): the nice below, as procs does for sitl and the daemon
    try:  # else the nice of sitl and the daemon (on Linux a thread id's nice is that thread's alone)
        os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), NICE)
    except (OSError, AttributeError):
        pass
HEARTBEAT_ID = 0
GLOBAL_POSITION_INT_ID = 33
SET_MODE_ID = 11
COMMAND_LONG_ID = 76
COMMAND_ACK_ID = 77
SET_ATTITUDE_TARGET_ID = 82
DO_SET_MODE_CMD = 176
MAV_CMD_NAV_LAND = 21
MAV_CMD_USER_2 = 31011  # precland's abort (companion/session.py)


def _heartbeat_custom_mode(data: bytes) -> int | None:
    """custom_mode (uint32, first in the payload) of the first HEARTBEAT from system 1 in a datagram."""
    i = 0
    while i + 12 <= len(data) and data[i] == MAVLINK2_MAGIC:
        plen, incompat = data[i + 1], data[i + 2]
        msgid = data[i + 7] | (data[i + 8] << 8) | (data[i + 9] << 16)
        if msgid == HEARTBEAT_ID and data[i + 5] == 1:
            payload = data[i + 10:i + 10 + plen] + bytes(9)  # MAVLink 2 trims trailing zeros
            return int.from_bytes(payload[:4], "little")
        i += 12 + plen + (13 if incompat & 0x01 else 0)
    return None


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
    # more of the daemon's ports fuzzed the same way (fuzz_n each, own thread and Generator): (name, port)
    fuzz_extra: tuple[tuple[str, int], ...] = ()
    # commands injected into the daemon's port from the trigger on, as routed by the autopilot:
    # (source system id, command id, count, rate Hz); e.g. aborts from a system that is not a GCS
    inject: tuple[tuple[int, int, int, float], ...] = ()
    # datagrams injected as they are into the daemon's port from the trigger on, at inject_raw_hz
    # (e.g. commands unsigned or signed with another key), then each datagram of a GCS command
    # (system 255, COMMAND_LONG) captured before the trigger, sent again inject_captured times (a replay)
    inject_raw: tuple[bytes, ...] = ()
    inject_captured: int = 0
    inject_raw_hz: float = 20.0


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
    fuzzed_to: dict = field(default_factory=dict)  # port name ("autopilot", fuzz_extra's) -> datagrams
    injected: int = 0
    # After the autopilot's heartbeat first shows a mode other than the one at the trigger (a pilot
    # switch, a failsafe) or after ``mark()`` (a restart): what the daemon still sent.
    mode_changed_to: int | None = None
    setpoints_after: int = 0
    mode_requests_after: int = 0
    acks_from_daemon: dict = field(default_factory=dict)  # MAV_RESULT -> count, for injected commands
    injected_raw: int = 0  # fault.inject_raw datagrams sent
    captured: int = 0  # GCS command datagrams captured before the trigger
    replayed: int = 0  # ... and sent again after it
    # The forwarding thread's longest time between two passes of its loop while the landing flies
    # (arm() to landing_over(); normal: <= the 50 ms select timeout).  Much more means this process
    # was not scheduled: every datagram both ways waited, which is the machine's doing, not the
    # daemon's (scripts/faults.py: stall_ms).  Start-up (processes spawning, importing) and
    # teardown are not counted: 0.5-1.7 s passes there are common and change no landing.
    max_loop_gap_ms: float = 0.0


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
        self._mode_at_trigger: int | None = None
        self._last_mode: int | None = None
        self.t_over: float | None = None  # landing_over(): the loop-gap watch stops
        self.t_mark: float | None = None  # control messages from the daemon after this are counted
        self.mark_grace_s = 0.25  # a datagram the daemon sent before it read the heartbeat may be in flight
        self._watch_codec: Any = None
        self._captured: list[bytes] = []

    # -- control
    def start(self) -> "UdpFaultProxy":
        for t in self._threads:
            t.start()
        return self

    def arm(self, t: float | None = None) -> None:
        self.t_armed = time.monotonic() if t is None else t
        if self.fault.fuzz_n > 0:
            # one thread and one Generator (seeded from the proxy's) per port: Generators are not thread-safe
            for name, addr in [("autopilot", self.daemon_addr)] + [(n, (self.host, p)) for n, p in self.fault.fuzz_extra]:
                rng = np.random.default_rng(int(self.rng.integers(0, 2**63)))
                th = threading.Thread(target=self._fuzz, args=(name, addr, rng), name=f"udp-fuzz-{name}", daemon=True)
                self._threads.append(th)
                th.start()

    def landing_over(self, t: float | None = None) -> None:
        """The landing ended: stop watching the loop's gaps (the processes are being stopped)."""
        self.t_over = time.monotonic() if t is None else t

    def trigger(self, t: float | None = None) -> None:
        self.t_triggered = time.monotonic() if t is None else t
        self._mode_at_trigger = self._last_mode
        if self.fault.inject_raw or self.fault.inject_captured:
            th = threading.Thread(target=self._inject_raw, name="udp-inject-raw", daemon=True)
            self._threads.append(th)
            th.start()
        if self.fault.inject:
            th = threading.Thread(target=self._inject, name="udp-inject", daemon=True)
            self._threads.append(th)
            th.start()

    def mark(self, t: float | None = None, grace_s: float = 0.0) -> None:
        """Count the daemon's setpoints / mode requests from now on (``t``) plus ``grace_s``."""
        self.mark_grace_s = grace_s
        self.t_mark = time.monotonic() if t is None else t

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
        t_prev = time.monotonic()
        while not self._stop.is_set():
            timeout = 0.05
            if self._heap:
                timeout = max(0.0, min(timeout, self._heap[0][0] - time.monotonic()))
            try:
                ready, _, _ = select.select([self.a, self.b], [], [], timeout)
            except (OSError, ValueError):
                return
            now = time.monotonic()
            if self.t_armed is not None and self.t_over is None:
                self.stats.max_loop_gap_ms = max(self.stats.max_loop_gap_ms, (now - t_prev) * 1e3)
            t_prev = now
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

    def _watch(self, direction: int, data: bytes, now: float) -> None:
        """The autopilot's mode (its HEARTBEAT custom_mode) and, after the mark, the daemon's
        SET_ATTITUDE_TARGET / mode requests / COMMAND_ACKs; bytes only, never the simulator's state."""
        ids = mav2_ids(data)
        if direction == 0:
            if any(m == HEARTBEAT_ID and sy == 1 for sy, m in ids):
                mode = _heartbeat_custom_mode(data)
                if mode is not None:
                    self._last_mode = mode
                    if (self.t_triggered is not None and self._mode_at_trigger is not None and self.t_mark is None
                            and mode != self._mode_at_trigger):
                        self.stats.mode_changed_to = mode
                        self.mark(now, self.mark_grace_s)
            return
        if self.t_mark is None and not self.fault.inject:
            return
        if any(m in (SET_ATTITUDE_TARGET_ID, COMMAND_LONG_ID, SET_MODE_ID, COMMAND_ACK_ID) for _, m in ids):
            if self._watch_codec is None:
                from companion.mavlink_codec import MavCodec

                self._watch_codec = MavCodec(255, 0)
            for msg in self._watch_codec.decode_datagram(data):
                mid = msg.get_msgId()
                if mid == COMMAND_ACK_ID and self.fault.inject and self.t_triggered is not None:
                    if any(int(msg.command) == c for _, c, _, _ in self.fault.inject):
                        k = int(msg.result)
                        self.stats.acks_from_daemon[k] = self.stats.acks_from_daemon.get(k, 0) + 1
                if self.t_mark is None or now < self.t_mark + self.mark_grace_s:
                    continue
                if mid == SET_ATTITUDE_TARGET_ID:
                    self.stats.setpoints_after += 1
                elif mid == SET_MODE_ID or (mid == COMMAND_LONG_ID and int(msg.command) == DO_SET_MODE_CMD):
                    self.stats.mode_requests_after += 1

    def _from(self, direction: int, data: bytes, now: float) -> None:
        f = self.fault
        try:
            self._watch(direction, data, now)
        except Exception:  # noqa: BLE001 - watching must never stop the forwarding
            pass
        if (direction == 0 and f.inject_captured and self.t_triggered is None and len(self._captured) < 8
                and (255, COMMAND_LONG_ID) in mav2_ids(data)):
            self._captured.append(data)  # a GCS command as the router forwarded it (signature and all)
            self.stats.captured += 1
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

    def _inject(self) -> None:
        """``fault.inject``: COMMAND_LONGs to the daemon (system 1, component 191) from the given
        source systems, at their rates, from a socket of their own (as the autopilot's router
        forwards a GCS's command; the daemon does not check where a datagram came from)."""
        from companion.mavlink_codec import MavCodec, mavlink

        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            plan: list[tuple[float, int, int]] = []  # (due, sysid, command)
            t0 = time.monotonic()
            for sysid, command, count, rate_hz in self.fault.inject:
                plan += [(t0 + k / rate_hz, sysid, command) for k in range(count)]
            plan.sort()
            codecs: dict[int, Any] = {}
            for due, sysid, command in plan:
                if self._stop.is_set():
                    return
                d = due - time.monotonic()
                if d > 0:
                    time.sleep(d)
                c = codecs.setdefault(sysid, MavCodec(sysid, 190))
                param2 = 2.0 if command == mavlink.MAV_CMD_NAV_LAND else 0.0
                msg = mavlink.MAVLink_command_long_message(1, 191, command, 0, 0, param2, 0, 0, 0, 0, 0)
                try:
                    s.sendto(c.encode(msg), self.daemon_addr)
                    self.stats.injected += 1
                except OSError:
                    pass
        finally:
            s.close()

    def _inject_raw(self) -> None:
        """``fault.inject_raw`` then the captured GCS commands (each ``inject_captured`` times) into the
        daemon's port, from a socket of their own, at ``inject_raw_hz``."""
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            plan = [(d, False) for d in self.fault.inject_raw]
            plan += [(d, True) for _ in range(self.fault.inject_captured) for d in list(self._captured)]
            for data, replay in plan:
                if self._stop.is_set():
                    return
                try:
                    s.sendto(data, self.daemon_addr)
                    if replay:
                        self.stats.replayed += 1
                    else:
                        self.stats.injected_raw += 1
                except OSError:
                    pass
                time.sleep(1.0 / self.fault.inject_raw_hz)
        finally:
            s.close()

    def _fuzz(self, name: str, addr: tuple[str, int], rng: np.random.Generator) -> None:
        """Random datagrams and mutated copies of real frames into one of the daemon's ports from a
        process of its own (a stranger on the network: its own socket, normal priority, not sharing
        this process's interpreter lock with the proxy's forwarding), at ``fuzz_rate_hz``; this
        thread only follows its count."""
        import multiprocessing as mp

        ctx = mp.get_context("fork")
        sent = ctx.Value("q", 0, lock=False)
        seed = int(rng.integers(0, 2**63))
        p = ctx.Process(target=_fuzz_process, args=(addr, self.fault.fuzz_n, self.fault.fuzz_rate_hz, seed, sent),
                        name=f"fuzz-{name}", daemon=True)
        p.start()
        try:
            while p.is_alive() and not self._stop.is_set():
                p.join(0.1)
                self.stats.fuzzed_to[name] = int(sent.value)  # each thread writes its own key only
                self.stats.fuzzed = sum(self.stats.fuzzed_to.values())
        finally:
            if p.is_alive():
                p.terminate()
                p.join(2.0)
            self.stats.fuzzed_to[name] = int(sent.value)
            self.stats.fuzzed = sum(self.stats.fuzzed_to.values())


def _fuzz_process(addr: tuple[str, int], n: int, rate_hz: float, seed: int, sent: Any) -> None:
    """The fuzzer (a child process): ``n`` datagrams to ``addr``, half random bytes of random length,
    half a heartbeat-sized MAVLink 2 frame (the autopilot's ids) with 1-5 bytes changed."""
    try:  # a stranger's program: normal priority, whatever the fault matrix runs at
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except (OSError, AttributeError):
        pass
    data = _fuzz_corpus(np.random.default_rng(seed), n)  # made first: the send loop only sends
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    period = 1.0 / rate_hz
    t_next = time.monotonic()
    try:
        for d in data:
            try:
                s.sendto(d, addr)
                sent.value += 1
            except OSError:
                pass
            t_next += period
            dt = t_next - time.monotonic()
            if dt > 0:
                time.sleep(dt)
    finally:
        s.close()


def _fuzz_corpus(rng: np.random.Generator, n: int) -> list[bytes]:
    """``n`` fuzz datagrams (vectorised): odd ones random bytes of length 1-299, even ones the
    heartbeat-sized template with 1-5 random bytes set to random values."""
    template = np.frombuffer(bytes([MAVLINK2_MAGIC, 9, 0, 0, 0, 1, 1, 0, 0, 0]) + bytes(9) + b"\x00\x00", np.uint8)
    n_mut, n_rand = (n + 1) // 2, n // 2
    mut = np.tile(template, (n_mut, 1))
    k = rng.integers(1, 6, n_mut)
    for j in range(5):  # up to 5 changed bytes each (a position may repeat, as before)
        rows = np.nonzero(k > j)[0]
        mut[rows, rng.integers(0, len(template), len(rows))] = rng.integers(0, 256, len(rows), dtype=np.uint8)
    lens = rng.integers(1, 300, n_rand)
    blob = rng.integers(0, 256, int(lens.sum()), dtype=np.uint8).tobytes()
    ends = np.cumsum(lens)
    rand = [blob[e - ln:e] for e, ln in zip(ends.tolist(), lens.tolist())]
    out: list[bytes] = []
    for i in range(n):
        out.append(mut[i // 2].tobytes() if i % 2 == 0 else rand[i // 2])
    return out


# ------------------------------------------------------------------ camera (TCP, frame-aware)
STAMP_JUMPS_S = (-0.5, 0.5, -0.02, 0.01)  # capture-stamp offsets, frame after frame, while jumping


@dataclass(frozen=True)
class CameraFault:
    outage_s: float = 0.0  # no frames for this long (triggered)
    frozen_s: float = 0.0  # the last frame before the trigger re-sent in place of new ones, with fresh
    # frame ids and capture stamps (a driver stuck on one buffer) for this long (triggered)
    stamp_jump_s: float = 0.0  # for this long: capture stamps moved by STAMP_JUMPS_S in turn (triggered)
    corrupt_s: float = 0.0  # for this long, frame after frame in turn: a quarter of the image noise, a
    # header whose payload does not match its size, an intact frame; and once a header with a bad magic
    # (the stream out of sync: the source must reconnect) (triggered)
    die_s: float = 0.0  # the camera server dies: connections closed and refused for this long (triggered)


@dataclass
class CameraStatsP:
    frames: int = 0
    withheld: int = 0
    frozen: int = 0
    stamp_jumped: int = 0
    corrupted: int = 0
    bad_size: int = 0
    desync: int = 0
    refused: int = 0


class CameraFaultProxy:
    """Between sitl's camera server (TCP) and the daemon: whole frames forwarded, withheld or replaced."""

    def __init__(self, listen_port: int, upstream_port: int, fault: CameraFault, host: str = "127.0.0.1",
                 rng: np.random.Generator | None = None) -> None:
        from vision.sources import HEADER

        self.rng = rng if rng is not None else np.random.default_rng(0)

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
            if self._dead(time.monotonic()):
                self.stats.refused += 1  # the camera is gone: the connection is closed at once
                down.close()
                continue
            threading.Thread(target=self._serve, args=(down,), daemon=True).start()

    def _dead(self, now: float) -> bool:
        trig = self.t_triggered
        return trig is not None and 0.0 <= now - trig < self.fault.die_s

    def _in(self, now: float, length_s: float) -> bool:
        trig = self.t_triggered
        return trig is not None and 0.0 <= now - trig < length_s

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
        k_fault = 0
        rng = self.rng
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
                    if self._dead(now):
                        return  # the server died: this connection ends (finally closes both)
                    if self._in(now, self.fault.stamp_jump_s):
                        f = list(H.unpack(head[:H.size]))
                        jump = STAMP_JUMPS_S[self.stats.stamp_jumped % len(STAMP_JUMPS_S)]
                        f[4] = max(0, int(f[4] + jump * 1e6))
                        head = H.pack(*f) + head[H.size:]
                        self.stats.stamp_jumped += 1
                    if self._in(now, self.fault.corrupt_s):
                        if self.stats.desync == 0:  # once: after it the reconnected stream is served
                            self.stats.desync += 1
                            down.sendall(b"JUNK" + head[4:])  # bad magic: the reader must drop and reconnect
                            continue  # (the source closes its end; the next connection is served anew)
                        k_fault += 1
                        f = list(H.unpack(head[:H.size]))
                        if k_fault % 3 == 1:
                            b = bytearray(payload)
                            q = len(b) // 4
                            b[q:2 * q] = rng.integers(0, 256, q, dtype=np.uint8).tobytes()
                            payload = bytes(b)
                            self.stats.corrupted += 1
                        elif k_fault % 3 == 2:
                            payload = payload[: len(payload) // 2]  # consistent length, wrong for w x h
                            f[8] = len(payload)
                            head = H.pack(*f) + head[H.size:]
                            self.stats.bad_size += 1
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

