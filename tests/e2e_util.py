"""Helpers for tests/test_e2e_*.py: one loopback world of separate processes (see companion.procs)."""

from __future__ import annotations

import re
import time
from contextlib import ExitStack, contextmanager
from pathlib import Path
from typing import Iterator

from companion import procs

SCENARIO = "e2e_arc"
LAND_TIMEOUT_S = 90.0


@contextmanager
def world(tmp_path: Path, flavour: str = "px4", *, seed: int = 1, camera: bool = True, sitl_stdin: bool = False,
          scenario: str = SCENARIO, sitl_extra: list[str] | None = None,
          config: str | None = None) -> Iterator[tuple[procs.Ports, procs.Proc, procs.Proc]]:
    ports = procs.Ports()
    rec = tmp_path / "records"
    with ExitStack() as st:
        sitl = st.enter_context(procs.Proc("sitl", procs.sitl_argv(flavour, scenario, seed, ports, truth_log=str(tmp_path / "truth.jsonl"),
                                                                           extra=sitl_extra),
                                           stdin=sitl_stdin, nice=procs.REALTIME_NICE))
        comp = st.enter_context(procs.Proc("companion", procs.companion_argv(
            config or f"config/sitl-{flavour}.yaml", ports, record_dir=str(rec), camera=None if camera else "none"),
                                           nice=procs.REALTIME_NICE))
        try:
            yield ports, sitl, comp
        except BaseException:
            for pr in (sitl, comp):  # the whole story on disk, the end of it in the report
                (tmp_path / f"{pr.name}.log").write_text("\n".join(pr.stderr + ["--- stdout ---"] + pr.stdout))
            print(f"full logs in {tmp_path}")
            print(stalls(sitl, comp))  # was it the machine? (a 1 s stall hands any landing back)
            print(sitl.tail(40))
            print(comp.tail(60))
            raise


def stalls(sitl: procs.Proc, comp: procs.Proc) -> str:
    """How long the real-time processes were not scheduled: sitl's most behind the wall clock and the
    daemon's worst control tick (its status line's late=N/max), for a failure's report."""
    behind = next((m.group(1) for ln in reversed(sitl.stderr) if (m := re.search(r"max_behind=([0-9.]+)s", ln))), "<0.1")
    late = next((m.group(1) for ln in reversed(comp.stderr) if (m := re.search(r" late=\d+/([0-9.]+)ms", ln))), "?")
    return f"stalls: sitl at most {behind} s behind the wall clock, the daemon's worst control tick {late} ms late"


def land(ports: procs.Ports, comp: procs.Proc, tries: int = 8) -> None:
    """`scripts/gcs land` until accepted (right after start-up the target GPS / frames may not be in)."""
    assert procs.companion_ready(comp, 30.0), "companion never got TIMESYNC + camera frames"
    for _ in range(tries):
        r = procs.run_gcs("land", ports)
        if r.returncode == 0:
            return
        time.sleep(1.5)
    raise AssertionError(f"landing not accepted: {r.stdout} {r.stderr}")


def wait_phase(comp: procs.Proc, phase: str, timeout_s: float) -> bool:
    """Wait for the daemon's STATUSTEXT of ``phase``; fails at once, with the reason, if the landing ends first."""
    line = comp.wait_line(lambda s: f"statustext precland: {phase}" in s or "msg=landing ended:" in s, timeout_s)
    if line is not None and "msg=landing ended:" in line and phase.lower() not in line.lower():
        raise AssertionError(f"landing ended before {phase}: {line.split('msg=', 1)[1]}")
    return line is not None


def sitl_mode(sitl: procs.Proc) -> str:
    for ln in reversed(sitl.stderr):
        m = re.search(r" mode=(\S+) ", ln)
        if m:
            return m.group(1)
    return ""


def sitl_alt(sitl: procs.Proc) -> float:
    for ln in reversed(sitl.stderr):
        m = re.search(r" alt=\s*(-?[\d.]+)m", ln)
        if m:
            return float(m.group(1))
    return float("nan")


def assert_landed_on_pad(td: dict | None) -> None:
    assert td is not None, "no TOUCHDOWN"
    assert td["on_pad"], td
    assert td["error_m"] < 0.5, td
    assert abs(td["vz_mps"]) < 1.5 and td["tilt_deg"] < 20.0, td


