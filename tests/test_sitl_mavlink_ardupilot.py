"""pymavlink against ``python -m sitl --flavour ardupilot`` as a separate process: GUIDED rules."""

from __future__ import annotations

import math
import time

import pytest
from scipy.spatial.transform import Rotation

from companion import frames
from companion.mavlink_codec import mavlink as M
from sitl_process import MavClient, run_sitl

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(90)]


def _q(roll_deg=0.0, pitch_deg=0.0, yaw_ned_deg=0.0):
    R = Rotation.from_euler("ZYX", [math.radians(yaw_ned_deg), math.radians(pitch_deg), math.radians(roll_deg)])
    return frames.rotation_to_quat_wxyz(R)


def _stream(cl, seconds, q, thrust, rate_hz=20.0):
    t_end = time.monotonic() + seconds
    while time.monotonic() < t_end:
        cl.send(M.MAVLink_set_attitude_target_message(0, 1, 1, 0b111, q, 0, 0, 0, thrust))
        cl.recv_all(1.0 / rate_hz)


def _last(cl, mtype, within=0.5):
    msgs = [m for m in cl.recv_all(within) if m.get_type() == mtype and m.get_srcSystem() == 1]
    return msgs[-1] if msgs else None


@pytest.fixture
def ardu():
    with run_sitl("ardupilot", "thesis") as sp:
        cl = MavClient(sp.gcs_port)
        try:
            cl.wait_peer()
            cl.heartbeat()
            yield sp, cl
        finally:
            cl.close()


def test_ardupilot_identity_and_mode_rules(ardu):
    sp, cl = ardu
    hb = cl.wait_for("HEARTBEAT", 3.0, lambda m: m.get_srcSystem() == 1)
    assert hb.autopilot == M.MAV_AUTOPILOT_ARDUPILOTMEGA and hb.custom_mode == 5  # LOITER
    assert cl.command(M.MAV_CMD_DO_SET_MODE, 1, 0).result == M.MAV_RESULT_DENIED  # STABILIZE needs RC
    assert cl.command(M.MAV_CMD_DO_SET_MODE, 1, 77).result == M.MAV_RESULT_UNSUPPORTED
    assert cl.command(M.MAV_CMD_DO_SET_MODE, 1, 20).result == M.MAV_RESULT_ACCEPTED  # GUIDED_NOGPS
    hb = cl.wait_for("HEARTBEAT", 3.0, lambda m: m.get_srcSystem() == 1 and m.custom_mode == 20)
    assert hb is not None


def test_ardupilot_thrust_as_climb_rate_then_guid_options_thrust(ardu):
    sp, cl = ardu
    assert cl.command(M.MAV_CMD_DO_SET_MODE, 1, 20).result == M.MAV_RESULT_ACCEPTED
    _stream(cl, 2.0, _q(), 0.5)
    gp = _last(cl, "GLOBAL_POSITION_INT")
    assert abs(gp.vz) < 40  # cm/s: 0.5 holds altitude
    _stream(cl, 2.0, _q(), 0.9)  # (0.9-0.5)*2*2.5 = 2 m/s climb
    gp = _last(cl, "GLOBAL_POSITION_INT")
    assert -gp.vz / 100.0 == pytest.approx(2.0, abs=0.5)
    # GUID_OPTIONS bit 3: thrust is thrust; 0.2 is far below hover, it sinks
    cl.send(M.MAVLink_param_set_message(1, 1, b"GUID_OPTIONS", 8.0, M.MAV_PARAM_TYPE_INT32))
    pv = cl.wait_for("PARAM_VALUE", 2.0, lambda m: m.param_id == "GUID_OPTIONS")
    assert pv is not None and pv.param_value == 8.0
    _stream(cl, 1.0, _q(), 0.2)
    gp = _last(cl, "GLOBAL_POSITION_INT")
    assert gp.vz / 100.0 > 1.0  # NED: positive = descending


def test_ardupilot_guid_timeout_levels_and_keeps_mode(ardu):
    sp, cl = ardu
    assert cl.command(M.MAV_CMD_DO_SET_MODE, 1, 20).result == M.MAV_RESULT_ACCEPTED
    _stream(cl, 1.5, _q(pitch_deg=-8.0), 0.5)
    att = _last(cl, "ATTITUDE")
    assert math.degrees(att.pitch) == pytest.approx(-8.0, abs=2.0)
    cl.recv_all(1.0)  # within GUID_TIMEOUT (3 s) it keeps the last target
    att = _last(cl, "ATTITUDE")
    assert math.degrees(att.pitch) == pytest.approx(-8.0, abs=2.5)
    cl.recv_all(2.5)
    att = _last(cl, "ATTITUDE")
    assert abs(math.degrees(att.pitch)) < 2.0 and abs(math.degrees(att.roll)) < 2.0
    hb = cl.wait_for("HEARTBEAT", 2.0, lambda m: m.get_srcSystem() == 1)
    assert hb.custom_mode == 20
