"""End to end, sensor mode (issue 15): `python -m sitl` + `python -m companion` (mode: sensor) + `scripts/gcs`.

precland only sends LANDING_TARGET; the GCS starts the *autopilot's own* precision landing
(PX4: MAV_CMD_NAV_LAND param2 = 2 to the autopilot -> AUTO.PRECLAND; ArduPilot: PLND_ENABLED /
PLND_TYPE set by PARAM_SET, then NAV_LAND -> LAND with PLND), which lands on a stationary pad.
The sitl counts every setpoint / mode / arming / land command per link: from the companion's
link there must be none.
"""

from __future__ import annotations

import re
import socket
import time
from pathlib import Path

import pytest

from companion import procs
from companion.mavlink_codec import MavCodec, mavlink
from e2e_util import assert_landed_on_pad, world

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(240), pytest.mark.xdist_group("e2e_realtime")]

SCENARIO = "e2e_precland_stationary"


def _last(proc: procs.Proc, pattern: str) -> str | None:
    for ln in reversed(proc.stderr):
        m = re.search(pattern, ln)
        if m:
            return m.group(1)
    return None


def _wait(pred, timeout_s: float) -> bool:
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        if pred():
            return True
        time.sleep(0.2)
    return False


def _landing_targets(sitl: procs.Proc) -> int:
    v = _last(sitl, r" landing_target=(\d+)")
    return int(v) if v is not None else 0


def _api_control(sitl: procs.Proc) -> int | None:
    v = _last(sitl, r" control_in=api:(\d+)")
    return int(v) if v is not None else None


def _param_set(ports: procs.Ports, values: dict[str, float]) -> dict[str, float]:
    """PARAM_SET over sitl's GCS link (as a GCS does); returns the PARAM_VALUEs that came back."""
    codec = MavCodec(255, 190)
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", ports.gcs))
    s.settimeout(0.3)
    got: dict[str, float] = {}
    try:
        t_end = time.monotonic() + 10.0
        while time.monotonic() < t_end and set(got) != set(values):
            for name, v in values.items():
                if name not in got:
                    s.sendto(codec.encode(mavlink.MAVLink_param_set_message(
                        1, 1, name.encode(), float(v), mavlink.MAV_PARAM_TYPE_INT32)), ("127.0.0.1", ports.sitl_gcs_bind))
            try:
                data, _ = s.recvfrom(65536)
            except socket.timeout:
                continue
            for m in codec.decode_datagram(data):
                if m.get_type() == "PARAM_VALUE":
                    pid = m.param_id if isinstance(m.param_id, str) else m.param_id.decode()
                    if pid.rstrip("\x00") in values:
                        got[pid.rstrip("\x00")] = float(m.param_value)
    finally:
        s.close()
    return got


def _fly_autopilot_precland(tmp_path: Path, flavour: str) -> None:
    with world(tmp_path, flavour, scenario=SCENARIO, config=f"config/sitl-{flavour}-sensor.yaml") as (ports, sitl, comp):
        assert procs.companion_ready(comp, 30.0), "companion never got TIMESYNC + camera frames"
        if flavour == "ardupilot":
            got = _param_set(ports, {"PLND_ENABLED": 1, "PLND_TYPE": 1})
            assert got == {"PLND_ENABLED": 1.0, "PLND_TYPE": 1.0}, got
        # LANDING_TARGET streams before anyone asks for a landing (camera rate, pad in view)
        assert _wait(lambda: _landing_targets(sitl) > 5, 30.0), sitl.tail(5)
        r = procs.run_gcs("land", ports, "--target-component", "1")  # to the AUTOPILOT, not the companion
        assert r.returncode == 0, r.stdout + r.stderr
        td = procs.touchdown_of(sitl, 90.0)
        assert_landed_on_pad(td)
        assert td["error_m"] < 0.3, td
        # the autopilot flew it: not one setpoint / mode change / arming command from the companion's link
        assert _api_control(sitl) == 0, sitl.tail(3)
        sp = _last(comp, r" sp=(\d+)")
        assert sp == "0", comp.tail(3)
        assert int(_last(comp, r" sensor_lt=(\d+)") or 0) > 5


def test_px4_precland_fed_by_sensor_mode_lands_on_pad(tmp_path: Path) -> None:
    _fly_autopilot_precland(tmp_path, "px4")


def test_ardupilot_plnd_fed_by_sensor_mode_lands_on_pad(tmp_path: Path) -> None:
    _fly_autopilot_precland(tmp_path, "ardupilot")


def test_sensor_mode_refuses_to_fly_and_sends_no_control(tmp_path: Path) -> None:
    """A land command to the companion in sensor mode is DENIED with advice; nothing that flies is sent."""
    with world(tmp_path, "px4", scenario=SCENARIO, config="config/sitl-px4-sensor.yaml") as (ports, sitl, comp):
        assert procs.companion_ready(comp, 30.0)
        assert _wait(lambda: _landing_targets(sitl) > 5, 30.0), sitl.tail(5)
        r = procs.run_gcs("land", ports)  # to the companion (component 191)
        assert r.returncode == 1, r.stdout + r.stderr
        assert "sensor mode" in (r.stdout + r.stderr)
        n0 = _landing_targets(sitl)
        time.sleep(4.0)
        assert _landing_targets(sitl) > n0 + 3  # still the sensor, every frame with the pad
        assert _api_control(sitl) == 0, sitl.tail(3)
        assert _last(sitl, r" mode=(\S+) ") == "AUTO.LOITER"
        assert not any(ln.startswith("TOUCHDOWN") for ln in sitl.stdout)
