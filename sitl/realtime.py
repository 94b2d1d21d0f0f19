"""The real-time driver: one asyncio loop stepping World + Autopilot + MAVLink face on UDP.

Links as PX4 SITL has them: an offboard-API link that sends to
127.0.0.1:14540 (where MAVSDK's ``udpin://0.0.0.0:14540`` listens) and a GCS
link that sends to 127.0.0.1:14550.  Each link's socket is bound locally
(``bind_host``, ``local_port``; 0 = any free port) and answers whoever talks
to it: the peer address becomes the source of the last received datagram.

Extension seam: ``step_hooks`` are called after every simulation step with
``(sim, readings)``; the camera renderer sends its frames from one (it can use
``sim.world.camera_pose`` / ``pad_pose`` and ``sim.world.t_s``).  Hooks must be quick
or hand work to a thread; an exception in a hook is counted and reported on the
status line, never fatal.
"""

from __future__ import annotations

import asyncio
import json
import math
import signal
import socket
import sys
import time
from dataclasses import dataclass
from typing import Any, Callable, TextIO

from sitl.autopilot import Autopilot
from sitl.mavlink_face import MavlinkFace

StepHook = Callable[["RealtimeSim", list], None]


@dataclass(frozen=True)
class LinkConfig:
    name: str
    local_port: int          # 0 = any free port
    remote_host: str
    remote_port: int


class _LinkProtocol(asyncio.DatagramProtocol):
    def __init__(self, sim: "RealtimeSim", link: LinkConfig) -> None:
        self.sim = sim
        self.link = link
        self.transport: asyncio.DatagramTransport | None = None
        self.peer: tuple[str, int] = (link.remote_host, link.remote_port)
        self.rx = 0
        self.tx_errors = 0

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = transport  # type: ignore[assignment]
        sock = transport.get_extra_info("socket")
        if sock is not None:  # room for bursts (a GCS's parameter download, a fuzzer)
            try:
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
            except OSError:
                pass

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        self.rx += 1
        self.peer = (addr[0], addr[1])  # answer whoever talks to us
        self.sim.face.on_datagram(self.link.name, data)

    def error_received(self, exc: Exception) -> None:  # ICMP port unreachable etc.: nobody listening yet
        self.tx_errors += 1

    def send(self, data: bytes) -> None:
        if self.transport is None:
            return
        try:
            self.transport.sendto(data, self.peer)
        except OSError:
            self.tx_errors += 1


class RealtimeSim:
    """Runs the sans-IO autopilot in real time on UDP links until stopped."""

    def __init__(
        self,
        autopilot: Autopilot,
        links: list[LinkConfig],
        *,
        bind_host: str = "127.0.0.1",
        step_hz: float = 100.0,
        speed: float = 1.0,
        duration_s: float = 0.0,
        status_interval_s: float = 1.0,
        status_out: TextIO | None = None,
        events_out: TextIO | None = None,
        console_in: TextIO | None = None,
    ) -> None:
        if not (step_hz > 0 and math.isfinite(step_hz)):
            raise ValueError(f"step rate must be > 0 Hz, got {step_hz!r}")
        if not (speed > 0 and math.isfinite(speed)):
            raise ValueError(f"speed must be > 0, got {speed!r}")
        self.ap = autopilot
        self.world = autopilot.world
        self.face = MavlinkFace(autopilot, tuple(l.name for l in links))
        self.link_cfgs = links
        self.bind_host = bind_host
        self.dt_s = 1.0 / step_hz
        self.speed = speed
        self.duration_s = duration_s
        self.status_interval_s = status_interval_s
        self.status_out = status_out if status_out is not None else sys.stderr
        self.events_out = events_out if events_out is not None else sys.stdout
        self.console_in = console_in
        self.step_hooks: list[StepHook] = []
        self.hook_errors = 0
        self.protocols: dict[str, _LinkProtocol] = {}
        self._stop = asyncio.Event()
        self._touchdown_reported = False
        self.lag_s = 0.0
        self.max_behind_s = 0.0  # the most the simulation was behind the wall clock when it woke
        self.slips = 0

    # ------------------------------------------------------------------ control
    def stop(self) -> None:
        self._stop.set()

    def local_ports(self) -> dict[str, int]:
        out = {}
        for name, p in self.protocols.items():
            if p.transport is not None:
                out[name] = p.transport.get_extra_info("sockname")[1]
        return out

    async def run(self) -> None:
        loop = asyncio.get_running_loop()
        for lc in self.link_cfgs:
            _, proto = await loop.create_datagram_endpoint(
                lambda lc=lc: _LinkProtocol(self, lc), local_addr=(self.bind_host, lc.local_port))
            self.protocols[lc.name] = proto  # type: ignore[assignment]
        for sig in (signal.SIGINT, signal.SIGTERM):
            try:
                loop.add_signal_handler(sig, self.stop)
            except (NotImplementedError, RuntimeError):
                pass
        console_fd = self._attach_console(loop)
        ports = self.local_ports()
        self._status(f"sitl: {self.ap.flavour} scenario={self.world.scenario.name} links=" + " ".join(
            f"{lc.name}:{self.bind_host}:{ports.get(lc.name)}->{lc.remote_host}:{lc.remote_port}"
            for lc in self.link_cfgs))
        try:
            await self._loop()
        finally:
            if console_fd is not None:
                try:
                    loop.remove_reader(console_fd)
                except Exception:  # noqa: BLE001
                    pass
            for p in self.protocols.values():
                if p.transport is not None:
                    p.transport.close()
            self.world.close()

    async def _loop(self) -> None:
        t_wall0 = time.monotonic()
        t_sim0 = self.world.t_s
        next_status = time.monotonic()
        while not self._stop.is_set():
            target = t_sim0 + (time.monotonic() - t_wall0) * self.speed
            self.max_behind_s = max(self.max_behind_s, target - self.world.t_s)
            if target - self.world.t_s > 1.0:
                # more than a second behind (machine overloaded, process stopped): slip instead
                # of racing through it; counted on the status line
                self.slips += 1
                t_wall0 += (target - self.world.t_s) / self.speed
                target = self.world.t_s
            n = 0
            while self.world.t_s + 1e-9 < target and n < 50:  # catch up, but stay responsive
                self._step_once()
                self._flush()  # send as produced: a catch-up must not turn into a burst after a gap
                n += 1
            self.lag_s = max(0.0, target - self.world.t_s)
            self._flush()
            now = time.monotonic()
            if self.status_interval_s > 0 and now >= next_status:
                next_status = now + self.status_interval_s
                self._status(self.status_line())
            if self.duration_s > 0 and self.world.t_s - t_sim0 >= self.duration_s:
                break
            wait = (t_wall0 + (self.world.t_s + self.dt_s - t_sim0) / self.speed) - time.monotonic()
            try:
                await asyncio.wait_for(self._stop.wait(), timeout=max(wait, 0.0))
            except asyncio.TimeoutError:
                pass

    def _step_once(self) -> None:
        readings = self.ap.step(self.dt_s)
        self.face.tick()
        for hook in self.step_hooks:
            try:
                hook(self, readings)
            except Exception:  # noqa: BLE001 - a renderer bug must not stop the autopilot
                self.hook_errors += 1
        self._check_touchdown()

    def _flush(self) -> None:
        for link, data in self.face.poll():
            p = self.protocols.get(link)
            if p is not None:
                p.send(data)

    def _check_touchdown(self) -> None:
        td = getattr(self.world, "touchdown", None)
        if td is not None and not self._touchdown_reported:
            self._touchdown_reported = True
            d = json.loads(td.to_json()) if hasattr(td, "to_json") else dict(vars(td))
            print("TOUCHDOWN " + json.dumps(d, sort_keys=True), file=self.events_out, flush=True)

    # ------------------------------------------------------------------ status / console
    def status_line(self) -> str:
        line = self.face.status_line()
        peers = " ".join(f"{n}@{p.peer[0]}:{p.peer[1]}" for n, p in self.protocols.items() if p.rx)
        extra = f" lag={self.lag_s:.2f}s" if self.lag_s > 0.05 else ""
        if self.max_behind_s > 0.1:  # this process was not scheduled for that long at least once
            extra += f" max_behind={self.max_behind_s:.2f}s"
        if self.slips:
            extra += f" slips={self.slips}"
        if self.hook_errors:
            extra += f" hook_errors={self.hook_errors}"
        return f"{line}{extra}" + (f" [{peers}]" if peers else "")

    def _status(self, text: str) -> None:
        try:
            print(text, file=self.status_out, flush=True)
        except (OSError, ValueError):
            pass

    def _attach_console(self, loop: asyncio.AbstractEventLoop) -> int | None:
        src = self.console_in
        if src is None:
            return None
        try:
            fd = src.fileno()
        except (OSError, ValueError, AttributeError):
            return None

        def _readable() -> None:
            line = src.readline()
            if not line:  # EOF: no more console
                loop.remove_reader(fd)
                return
            reply = self.face.console_command(line)
            if reply:
                self._status(reply)

        try:
            loop.add_reader(fd, _readable)
        except (OSError, ValueError, NotImplementedError, PermissionError):
            return None
        return fd
