"""The stable interface: `python -m sitl --flavour F --scenario S` and `python -m companion --config
config/sitl-F.yaml` find each other on loopback with no other flag (the fixed default ports), and a GCS
on udp 14550 sees the companion through sitl's router."""

from __future__ import annotations

import subprocess
import sys

import pytest

from companion import procs

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(120), pytest.mark.xdist_group("fixed_ports")]


@pytest.mark.parametrize("flavour", ["px4", "ardupilot"])
def test_presets_find_each_other_with_no_flags(flavour: str) -> None:
    with procs.Proc("sitl", [sys.executable, "-m", "sitl", "--flavour", flavour, "--scenario", "e2e_arc"]) as sitl, \
         procs.Proc("companion", [sys.executable, "-m", "companion", "--config", f"config/sitl-{flavour}.yaml"]) as comp:
        ok = procs.companion_ready(comp, 30.0)
        if not ok:
            print(sitl.tail(20), comp.tail(30), sep="\n")
        assert ok, "no TIMESYNC + camera frames over the default ports"
        assert any(f"ap={flavour}" in ln for ln in comp.stderr)
        r = subprocess.run([sys.executable, "scripts/gcs", "status", "--duration", "3"], cwd=procs.ROOT,
                           capture_output=True, text=True, timeout=30)
        assert r.returncode == 0, r.stdout + r.stderr
        assert "comp 191: ONBOARD_CONTROLLER" in r.stdout
