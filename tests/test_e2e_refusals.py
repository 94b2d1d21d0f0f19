"""End to end refusals: sitl + daemon + scripts/gcs as separate processes; the landing is refused with its reason."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from companion import procs
from e2e_util import sitl_mode, world

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(120), pytest.mark.xdist_group("e2e_realtime")]


def test_no_camera_landing_refused_with_reason(tmp_path: Path) -> None:
    with world(tmp_path, "px4", camera=False) as (ports, sitl, comp):
        assert comp.wait_line(lambda s: "tsync=ok" in s, 20.0)
        r = procs.run_gcs("land", ports)
        assert r.returncode != 0
        assert "no camera" in r.stdout and "DENIED" in r.stdout
        time.sleep(0.5)
        assert sitl_mode(sitl) == "AUTO.LOITER"


def test_disarmed_vehicle_landing_refused_not_armed(tmp_path: Path) -> None:
    with world(tmp_path, "px4", scenario="hover") as (ports, sitl, comp):  # on the ground, disarmed
        assert procs.companion_ready(comp, 30.0)
        r = procs.run_gcs("land", ports)
        assert r.returncode != 0
        assert "not armed" in r.stdout and "DENIED" in r.stdout
