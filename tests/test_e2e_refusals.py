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


def test_ardupilot_angle_max_below_the_landers_tilt_is_refused_by_name(tmp_path: Path) -> None:
    # the sitl-ardupilot preset flies lander_tuned (40 deg); an ArduPilot at Copter's default ANGLE_MAX
    # (30 deg) would clip every steeper setpoint, so the landing is refused before it starts
    ap_cfg = tmp_path / "ardupilot-30deg.yaml"
    text = (procs.ROOT / "config" / "autopilot" / "ardupilot.yaml").read_text()
    assert "max_tilt_deg: 45.0" in text
    ap_cfg.write_text(text.replace("max_tilt_deg: 45.0", "max_tilt_deg: 30.0"))
    with world(tmp_path, "ardupilot", sitl_extra=["--autopilot-config", str(ap_cfg)]) as (ports, sitl, comp):
        assert procs.companion_ready(comp, 30.0)
        out = ""
        for _ in range(10):  # right after start-up other reasons (ANGLE_MAX not yet read, target GPS) come first
            r = procs.run_gcs("land", ports)
            out = r.stdout
            if "ANGLE_MAX" in out and "not yet read" not in out:
                break
            time.sleep(1.0)
        assert r.returncode != 0 and "DENIED" in out
        assert "vehicle.max_tilt_deg 40 deg exceeds the autopilot's lean limit 30 deg" in out, out
        assert sitl_mode(sitl) != "GUIDED_NOGPS"
