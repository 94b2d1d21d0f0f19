"""pymavlink against ``python -m sitl --flavour px4`` as a separate process: mode / ACK / timeout rules."""

from __future__ import annotations

import json
import math
import signal
import time

import pytest

from companion import frames
from companion.mavlink_codec import mavlink as M
from sitl_process import MavClient, run_sitl

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(90)]

OFFBOARD, LOITER, LAND = 393216, 50593792, 100925440


def _hb(cl: MavClient, timeout=3.0):
    return cl.wait_for("HEARTBEAT", timeout, lambda m: m.get_srcSystem() == 1)


def _stream_setpoints(cl: MavClient, seconds: float, thrust: float, roll_deg: float = 0.0, yaw_ned_deg=0.0,
                      rate_hz: float = 20.0):
    from scipy.spatial.transform import Rotation

    R_ned_frd = Rotation.from_euler("ZYX", [math.radians(yaw_ned_deg), 0.0, math.radians(roll_deg)])
    q = frames.rotation_to_quat_wxyz(R_ned_frd)
    t_end = time.monotonic() + seconds
    while time.monotonic() < t_end:
        cl.send(M.MAVLink_set_attitude_target_message(0, 1, 1, 0b111, q, 0, 0, 0, thrust))
        cl.recv_all(1.0 / rate_hz)


@pytest.fixture
def px4():
    with run_sitl("px4", "thesis", stdin=True) as sp:
        cl = MavClient(sp.api_port)
        try:
            cl.wait_peer()
            cl.heartbeat()
            # 20 Hz heartbeats on this link so mode changes are seen quickly
            ack = cl.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_HEARTBEAT, 50000)
            assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
            yield sp, cl
        finally:
            cl.close()


def test_px4_identity_mode_and_basic_acks(px4):
    sp, cl = px4
    hb = _hb(cl)
    assert hb.autopilot == M.MAV_AUTOPILOT_PX4 and hb.type == M.MAV_TYPE_QUADROTOR
    assert hb.custom_mode == LOITER and hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED  # thesis: armed, holding
    ack = cl.command(31999)
    assert ack is not None and ack.result == M.MAV_RESULT_UNSUPPORTED
    ack = cl.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    assert any(m.get_type() == "AUTOPILOT_VERSION" for m in cl.seen) or cl.wait_for("AUTOPILOT_VERSION", 2.0)
    ack = cl.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    assert any(m.get_type() == "HOME_POSITION" for m in cl.seen) or cl.wait_for("HOME_POSITION", 2.0)
    es = cl.wait_for("EXTENDED_SYS_STATE", 2.0)
    assert es.landed_state == M.MAV_LANDED_STATE_IN_AIR
    ack = cl.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0)  # disarm in the air
    assert ack.result == M.MAV_RESULT_DENIED


def test_px4_offboard_denied_without_stream_then_failsafe_on_loss(px4):
    sp, cl = px4
    ack = cl.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6, 0)
    assert ack.result == M.MAV_RESULT_DENIED
    hover = 0.49
    _stream_setpoints(cl, 0.6, hover)
    cl.send(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 6, 0, 0, 0, 0, 0))
    t_end = time.monotonic() + 1.0
    ack = None
    while ack is None and time.monotonic() < t_end:
        cl.send(M.MAVLink_set_attitude_target_message(0, 1, 1, 0b111, [1, 0, 0, 0], 0, 0, 0, hover))
        ack = cl.wait_for("COMMAND_ACK", 0.05, lambda m: m.command == M.MAV_CMD_DO_SET_MODE)
    assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
    _stream_setpoints(cl, 1.0, hover)
    assert _hb(cl).custom_mode == OFFBOARD
    # stop streaming: COM_OF_LOSS_T (1 s) later the failsafe puts it in hold
    t_stop = time.monotonic()
    hb = cl.wait_for("HEARTBEAT", 3.0, lambda m: m.get_srcSystem() == 1 and m.custom_mode != OFFBOARD)
    dt = time.monotonic() - t_stop
    assert hb is not None and hb.custom_mode == LOITER
    assert 0.5 < dt < 1.5  # COM_OF_LOSS_T = 1 s (wall clock; the sim may catch up a little)
    failsafe_text = lambda m: m.get_type() == "STATUSTEXT" and "Failsafe" in m.text  # noqa: E731
    # The text may come in the datagram after the heartbeat that showed the mode change.
    assert any(failsafe_text(m) for m in cl.seen) or cl.wait_for("STATUSTEXT", 1.0, failsafe_text) is not None


def test_px4_pilot_console_mode_change_takes_control(px4):
    sp, cl = px4
    _stream_setpoints(cl, 0.5, 0.49)
    cl.send(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 6, 0, 0, 0, 0, 0))
    _stream_setpoints(cl, 0.5, 0.49)
    assert _hb(cl).custom_mode == OFFBOARD
    sp.proc.stdin.write("mode loiter\n")
    sp.proc.stdin.flush()
    t_end = time.monotonic() + 2.0
    seen = None
    while time.monotonic() < t_end and seen is None:
        cl.send(M.MAVLink_set_attitude_target_message(0, 1, 1, 0b111, [1, 0, 0, 0], 0, 0, 0, 0.49))
        seen = cl.wait_for("HEARTBEAT", 0.05, lambda m: m.get_srcSystem() == 1 and m.custom_mode == LOITER)
    assert seen is not None  # setpoints still streaming, but the pilot has control
    _stream_setpoints(cl, 0.5, 0.49)
    assert _hb(cl).custom_mode == LOITER


def test_px4_land_prints_touchdown_and_exits_cleanly_on_sigint(tmp_path):
    sc = tmp_path / "low.yaml"
    sc.write_text("name: low\nstart: {mode: airborne, p_e_m: [0, 0, 2.0], yaw_deg: 90}\n"
                  "target: {motion: stationary, p0_e_m: [0, 0, 0], deck_height_m: 0.3, deck_size_m: 1.0}\n")
    log = tmp_path / "truth.jsonl"
    with run_sitl("px4", str(sc), extra=("--speed", "3", "--truth-log", str(log))) as sp:
        cl = MavClient(sp.api_port)
        try:
            cl.wait_peer()
            ack = cl.command(M.MAV_CMD_NAV_LAND)
            assert ack.result == M.MAV_RESULT_ACCEPTED
            es = cl.wait_for("EXTENDED_SYS_STATE", 20.0, lambda m: m.landed_state == M.MAV_LANDED_STATE_ON_GROUND)
            assert es is not None
            hb = cl.wait_for("HEARTBEAT", 10.0, lambda m: m.get_srcSystem() == 1
                             and not (m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED))
            assert hb is not None  # disarmed after landing
        finally:
            cl.close()
        sp.proc.send_signal(signal.SIGINT)
        out, err = sp.proc.communicate(timeout=10)
        assert sp.proc.returncode == 0
    lines = [l for l in out.splitlines() if l.startswith("TOUCHDOWN ")]
    assert len(lines) == 1
    td = json.loads(lines[0][len("TOUCHDOWN "):])
    for k in ("on_pad", "error_m", "vz_mps", "vh_rel_mps", "tilt_deg"):
        assert k in td
    assert isinstance(td["on_pad"], bool) and abs(td["vz_mps"]) < 1.0 and td["tilt_deg"] < 10.0
    assert "mode=AUTO.LAND" in err  # status lines on stderr
    assert log.exists() and log.stat().st_size > 0


def test_sigterm_exits_cleanly_and_help_lists_scenarios():
    import subprocess
    import sys

    with run_sitl("px4", "hover") as sp:
        cl = MavClient(sp.gcs_port)
        try:
            cl.wait_peer()
        finally:
            cl.close()
        sp.proc.send_signal(signal.SIGTERM)
        sp.proc.communicate(timeout=10)
        assert sp.proc.returncode == 0
    out = subprocess.run([sys.executable, "-m", "sitl", "--help"], capture_output=True, text=True, timeout=30)
    assert out.returncode == 0 and "hover" in out.stdout and "thesis" in out.stdout
    bad = subprocess.run([sys.executable, "-m", "sitl", "--scenario", "no_such_scenario"], capture_output=True,
                         text=True, timeout=30)
    assert bad.returncode == 2 and "no such scenario" in bad.stderr
