"""`scripts/demo` (the README's main command) end to end on the short world: outcome line + PNG."""

from __future__ import annotations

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
    png = out / "demo.png"
    assert png.exists() and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_demo_hover_arms_takes_off_and_hovers(tmp_path: Path) -> None:
    r = subprocess.run([sys.executable, "scripts/demo", "--hover", "--hover-s", "6", "--free-ports", "--out", str(tmp_path)],
                       cwd=procs.ROOT, capture_output=True, text=True, timeout=90)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "arm: ACCEPTED" in r.stdout and "takeoff: ACCEPTED" in r.stdout
    assert " ARMED air " in r.stdout.splitlines()[-1]  # still flying (hovering) at the end
