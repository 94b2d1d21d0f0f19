"""`scripts/demo` (the README's main command) end to end on the short world: outcome line + PNG."""

from __future__ import annotations

import socket
import subprocess
import sys
from pathlib import Path

import pytest

from companion import procs

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(240), pytest.mark.xdist_group("e2e_realtime")]


def test_demo_lands_and_writes_png(tmp_path: Path) -> None:
    out = tmp_path / "demo"
    r = subprocess.run([sys.executable, "scripts/demo", "--scenario", "e2e_arc", "--free-ports", "--out", str(out), "--timeout", "120"],
                       cwd=procs.ROOT, capture_output=True, text=True, timeout=200)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    assert "TOUCHDOWN {" in r.stdout and "on_pad=True" in r.stdout
    assert "% of one core" in r.stdout
    # issue 14 (8): the ~45 s between RENDEZVOUS and TOUCHDOWN are not silent
    progress = [ln for ln in r.stdout.splitlines() if ln.startswith("progress: ")]
    assert progress and any("height" in ln and "m above pad" in ln for ln in progress), r.stdout[-3000:]
    # issue 14 (4, the demo's part): it says where its flight record is, and it is there
    rec = [ln.split("demo: flight record: ", 1)[1] for ln in r.stdout.splitlines() if ln.startswith("demo: flight record: ")]
    assert rec and (Path(rec[0]) / "events.jsonl").exists(), r.stdout[-2000:]
    png = out / "demo.png"
    assert png.exists() and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_demo_hover_arms_takes_off_and_hovers(tmp_path: Path) -> None:
    r = subprocess.run([sys.executable, "scripts/demo", "--hover", "--hover-s", "6", "--free-ports", "--out", str(tmp_path)],
                       cwd=procs.ROOT, capture_output=True, text=True, timeout=90)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "arm: ACCEPTED" in r.stdout and "takeoff: ACCEPTED" in r.stdout
    assert " ARMED air " in r.stdout.splitlines()[-1]  # still flying (hovering) at the end


def test_demo_bad_scenario_fails_at_once_with_the_cause(tmp_path: Path) -> None:
    """Issue 14 (9): not 30 s of waiting and "the companion did not get TIMESYNC"."""
    r = subprocess.run([sys.executable, "scripts/demo", "--scenario", "nosuch", "--free-ports", "--out", str(tmp_path)],
                       cwd=procs.ROOT, capture_output=True, text=True, timeout=180)
    assert r.returncode != 0
    assert "nosuch" in r.stderr and "no such scenario" in r.stderr, r.stderr[-2000:]
    assert "demo: sitl --flavour" not in r.stdout and "TIMESYNC" not in r.stderr  # refused before starting anything


def test_demo_with_a_port_taken_says_so_and_suggests_free_ports(tmp_path: Path) -> None:
    """Issue 14 (9): the demo's fixed GCS port held by another program (QGC, another demo)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind(("127.0.0.1", procs.Ports.defaults().gcs))
        except OSError:
            pass  # already held by someone else: the demo must say so all the same
        r = subprocess.run([sys.executable, "scripts/demo", "--out", str(tmp_path)], cwd=procs.ROOT,
                           capture_output=True, text=True, timeout=180)
    assert r.returncode != 0
    assert "14550/udp" in r.stderr and "--free-ports" in r.stderr, r.stderr[-2000:]
    assert "demo: sitl --flavour" not in r.stdout  # refused before starting anything
