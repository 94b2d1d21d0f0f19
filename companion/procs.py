"""Separate processes on loopback: ``python -m sitl``, ``python -m companion``, ``scripts/gcs``.

Used by ``scripts/demo`` and the end-to-end tests, so both run exactly what a
user runs.  Every child is started in its own process group and
:meth:`Proc.stop` always ends it (SIGINT, then SIGKILL after a grace period);
use the processes as context managers so a failing test cannot leak them.
Output is collected by reader threads (the pipes never fill and block a
child), and lines can be waited for with a timeout.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

ROOT = Path(__file__).resolve().parents[1]


def free_port(kind: int = socket.SOCK_DGRAM) -> int:
    """A port free right now on 127.0.0.1 (UDP by default; SOCK_STREAM for TCP)."""
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass
class Ports:
    """One loopback world: where sitl sends offboard (the companion listens), GCS and camera ports."""

    offboard: int = field(default_factory=free_port)
    gcs: int = field(default_factory=free_port)
    camera: int = field(default_factory=lambda: free_port(socket.SOCK_STREAM))
    sitl_offboard_bind: int = field(default_factory=free_port)
    sitl_gcs_bind: int = field(default_factory=free_port)

    @classmethod
    def defaults(cls) -> "Ports":
        """The fixed ports of the shipped presets (14540 / 14550 / 5600)."""
        return cls(offboard=14540, gcs=14550, camera=5600, sitl_offboard_bind=14580, sitl_gcs_bind=18570)


def ports_in_use(ports: Ports) -> list[str]:
    """The loopback ports of ``ports`` that another program holds now (``"14550/udp"`` ...).

    Binds each the way its user will (UDP without SO_REUSEADDR, TCP with it, as a server does);
    a port that cannot be bound would make sitl or the companion exit, or two GCS listeners on
    one UDP port silently share its datagrams."""
    busy: list[str] = []
    checks = [(ports.offboard, socket.SOCK_DGRAM), (ports.gcs, socket.SOCK_DGRAM),
              (ports.sitl_offboard_bind, socket.SOCK_DGRAM), (ports.sitl_gcs_bind, socket.SOCK_DGRAM),
              (ports.camera, socket.SOCK_STREAM)]
    for port, kind in checks:
        with socket.socket(socket.AF_INET, kind) as s:
            if kind == socket.SOCK_STREAM:
                s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            try:
                s.bind(("127.0.0.1", port))
            except OSError:
                busy.append(f"{port}/{'udp' if kind == socket.SOCK_DGRAM else 'tcp'}")
    return busy


def exit_cause(proc: "Proc", n: int = 4) -> str:
    """``sitl exited (code 2): config error: nosuch: no such scenario ...``: the child's last words."""
    rc = proc.p.poll()
    lines = [ln for ln in proc.stderr if ln.strip()] or [ln for ln in proc.stdout if ln.strip()]
    errs = [ln for ln in lines if "error" in ln.lower() or "Errno" in ln or "cannot" in ln or "Traceback" in ln]
    said = (errs[-n:] if errs else lines[-n:])
    return f"{proc.name} exited (code {rc})" + (": " + " / ".join(s.strip() for s in said) if said else "")


def _try_nice(pid: int, value: int) -> None:
    try:
        os.setpriority(os.PRIO_PROCESS, pid, value)
    except OSError:  # not permitted: run at normal priority
        pass


REALTIME_NICE = -5  # for sitl and the companion in demo / e2e runs


class Proc:
    """A child process with collected stdout / stderr lines."""

    def __init__(self, name: str, argv: list[str], *, env: dict[str, str] | None = None, cwd: Path = ROOT, stdin: bool = False,
                 nice: int = 0) -> None:
        """``nice`` < 0 raises the child's priority where allowed (root / CAP_SYS_NICE), silently
        ignored otherwise: the real-time processes should not starve behind batch jobs."""
        self.name = name
        self.argv = argv
        e = dict(os.environ)
        e.setdefault("PYTHONUNBUFFERED", "1")
        if env:
            e.update(env)
        self.p = subprocess.Popen(
            argv,
            cwd=cwd,
            env=e,
            stdin=subprocess.PIPE if stdin else subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            bufsize=1,
            start_new_session=True,  # its own process group: stop() ends its children too
        )
        if nice:
            _try_nice(self.p.pid, nice)
        self.t_start = time.monotonic()
        self.stdout: list[str] = []
        self.stderr: list[str] = []
        self._cond = threading.Condition()
        self._threads = [
            threading.Thread(target=self._pump, args=(self.p.stdout, self.stdout), daemon=True),
            threading.Thread(target=self._pump, args=(self.p.stderr, self.stderr), daemon=True),
        ]
        for t in self._threads:
            t.start()

    def _pump(self, stream, sink: list[str]) -> None:  # noqa: ANN001
        for line in iter(stream.readline, ""):
            with self._cond:
                sink.append(line.rstrip("\n"))
                self._cond.notify_all()
        stream.close()

    def wait_line(self, pred: Callable[[str], bool], timeout_s: float, *, stream: str = "both") -> str | None:
        """The first line (already seen or coming) matching ``pred``, or None on timeout / exit."""
        t_end = time.monotonic() + timeout_s
        idx = {"stdout": 0, "stderr": 0}
        with self._cond:
            while True:
                for nm in ("stdout", "stderr"):
                    if stream not in ("both", nm):
                        continue
                    lines = getattr(self, nm)
                    for ln in lines[idx[nm]:]:
                        if pred(ln):
                            return ln
                    idx[nm] = len(lines)
                left = t_end - time.monotonic()
                if left <= 0 or (self.p.poll() is not None and all(not t.is_alive() for t in self._threads)):
                    return None
                self._cond.wait(min(left, 0.2))

    def send_line(self, text: str) -> None:
        if self.p.stdin is not None:
            self.p.stdin.write(text + "\n")
            self.p.stdin.flush()

    @property
    def alive(self) -> bool:
        return self.p.poll() is None

    def kill(self, sig: int = signal.SIGKILL) -> None:
        try:
            os.killpg(self.p.pid, sig)
        except ProcessLookupError:
            pass

    def stop(self, grace_s: float = 5.0) -> int | None:
        if self.p.poll() is None:
            self.kill(signal.SIGINT)
            try:
                self.p.wait(grace_s)
            except subprocess.TimeoutExpired:
                self.kill(signal.SIGKILL)
                self.p.wait(5.0)
        for t in self._threads:
            t.join(1.0)
        return self.p.returncode

    def cpu_s(self) -> float | None:
        """CPU seconds (user + system, all threads) used so far, from /proc (Linux)."""
        try:
            with open(f"/proc/{self.p.pid}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
            return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
        except (OSError, ValueError, IndexError):
            return None

    def tail(self, n: int = 30) -> str:
        return "\n".join([f"[{self.name} stderr] {ln}" for ln in self.stderr[-n:]] + [f"[{self.name} stdout] {ln}" for ln in self.stdout[-n:]])

    def __enter__(self) -> "Proc":
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


_SITL_HELP: str | None = None


def sitl_command() -> list[str]:
    """``python -m sitl``, or the command in ``$PRECLAND_SITL`` (another simulator build with the same CLI)."""
    env = os.environ.get("PRECLAND_SITL", "").split()
    return env or [sys.executable, "-m", "sitl"]


def sitl_has_flag(flag: str) -> bool:
    """Whether the sitl knows ``flag`` (the camera flags come from an optional extension)."""
    global _SITL_HELP
    if _SITL_HELP is None:
        r = subprocess.run(sitl_command() + ["--help"], cwd=ROOT, capture_output=True, text=True, timeout=60)
        _SITL_HELP = r.stdout
    return flag in _SITL_HELP


def sitl_argv(flavour: str, scenario: str, seed: int, ports: Ports, *, truth_log: str | None = None, extra: list[str] | None = None) -> list[str]:
    argv = sitl_command() + ["--flavour", flavour, "--scenario", scenario, "--seed", str(seed),
            "--api-port", str(ports.offboard), "--gcs-port", str(ports.gcs),
            "--api-local-port", str(ports.sitl_offboard_bind), "--gcs-local-port", str(ports.sitl_gcs_bind)]
    if sitl_has_flag("--camera-port"):
        argv += ["--camera-port", str(ports.camera)]
    if truth_log:
        argv += ["--truth-log", truth_log]
    return argv + list(extra or [])


def companion_argv(config: str, ports: Ports, *, record_dir: str | None = None, camera: str | None = None) -> list[str]:
    argv = [sys.executable, "-m", "companion", "--config", config,
            "--autopilot-url", f"udpin://127.0.0.1:{ports.offboard}",
            "--camera", camera if camera is not None else f"sitl://127.0.0.1:{ports.camera}"]
    if record_dir:
        argv += ["--record-dir", record_dir]
    return argv


def gcs_argv(action: str, ports: Ports, *extra: str) -> list[str]:
    return [sys.executable, str(ROOT / "scripts" / "gcs"), action, "--url", f"udpin://127.0.0.1:{ports.gcs}", *extra]


def run_gcs(action: str, ports: Ports, *extra: str, timeout_s: float = 30.0) -> subprocess.CompletedProcess:
    return subprocess.run(gcs_argv(action, ports, *extra), cwd=ROOT, capture_output=True, text=True, timeout=timeout_s)


def touchdown_of(sitl: Proc, timeout_s: float) -> dict | None:
    """Wait for sitl's ``TOUCHDOWN {json}`` line; the parsed dict or None."""
    ln = sitl.wait_line(lambda s: s.startswith("TOUCHDOWN "), timeout_s, stream="stdout")
    if ln is None:
        return None
    try:
        return json.loads(ln[len("TOUCHDOWN "):])
    except json.JSONDecodeError:
        return None


def companion_ready(comp: Proc, timeout_s: float) -> bool:
    """The daemon's status line shows TIMESYNC converged and camera frames arriving."""
    return comp.wait_line(lambda s: "status " in s and "tsync=ok" in s and "cam=" in s and "cam=0/0" not in s and "cam=none" not in s,
                          timeout_s) is not None
