"""The sans-IO MAVLink face of sitl: streams, commands and ACKs, routing, frames, bad input."""

from __future__ import annotations

import math
from collections import Counter

import numpy as np
import pytest

from companion import frames
from companion.mavlink_codec import MavCodec, mavlink
from sitl.autopilot import Autopilot
from sitl.mavlink_face import MavlinkFace
from sitl.scenario import load_scenario
from sitl.world import World

M = mavlink


def make(flavour="px4", scenario="thesis", seed=2):
    w = World(load_scenario(scenario), seed)
    ap = Autopilot(w, flavour)
    return ap, MavlinkFace(ap)


def run(ap, face, seconds, dt=0.01):
    for _ in range(int(round(seconds / dt))):
        ap.step(dt)
        face.tick()


def decode(face, client=None):
    client = client or MavCodec(255, 190)
    out = []
    for link, data in face.poll():
        for m in client.decode_datagram(data):
            out.append((link, m))
    return out


GCS = MavCodec(255, 190)
COMPANION = MavCodec(1, 191)


def cmd(face, link, command, *params, codec=GCS, target=(1, 1)):
    p = list(params) + [0.0] * (7 - len(params))
    face.on_datagram(link, codec.encode(M.MAVLink_command_long_message(target[0], target[1], command, 0, *p)))
    acks = [m for l, m in decode(face) if m.get_type() == "COMMAND_ACK" and m.command == command and l == link]
    return acks


def test_streams_at_configured_rates_on_both_links_and_target_as_its_own_system():
    ap, face = make()
    run(ap, face, 2.0)
    c = Counter((l, m.get_type(), m.get_srcSystem()) for l, m in decode(face))
    for link in ("api", "gcs"):
        assert c[(link, "HEARTBEAT", 1)] == 2
        assert 95 <= c[(link, "ATTITUDE_QUATERNION", 1)] <= 101  # 50 Hz
        assert 95 <= c[(link, "HIGHRES_IMU", 1)] <= 101
        assert 18 <= c[(link, "GLOBAL_POSITION_INT", 1)] <= 21  # 10 Hz
        for name in ("ATTITUDE", "GPS_RAW_INT", "LOCAL_POSITION_NED", "SCALED_PRESSURE", "ALTITUDE",
                     "DISTANCE_SENSOR", "EXTENDED_SYS_STATE", "SYS_STATUS", "TIMESYNC"):
            assert c[(link, name, 1)] >= 1, name
        # the target vehicle (scenario target_sysid = 2): heartbeat + its GPS at 10 Hz
        assert c[(link, "HEARTBEAT", 2)] == 2
        assert 18 <= c[(link, "GLOBAL_POSITION_INT", 2)] <= 21


def test_heartbeat_identity_and_px4_custom_mode():
    ap, face = make("px4")
    run(ap, face, 1.0)
    hb = [m for _, m in decode(face) if m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1][-1]
    assert hb.autopilot == M.MAV_AUTOPILOT_PX4 and hb.type == M.MAV_TYPE_QUADROTOR
    assert hb.custom_mode == 50593792  # AUTO.LOITER
    assert hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    ap2, face2 = make("ardupilot")
    run(ap2, face2, 1.0)
    hb = [m for _, m in decode(face2) if m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1][-1]
    assert hb.autopilot == M.MAV_AUTOPILOT_ARDUPILOTMEGA and hb.custom_mode == 5  # LOITER


def test_attitude_and_position_are_the_estimate_in_ned_frd():
    ap, face = make()
    run(ap, face, 1.0)
    msgs = [m for _, m in decode(face) if m.get_srcSystem() == 1]
    aq = [m for m in msgs if m.get_type() == "ATTITUDE_QUATERNION"][-1]
    R = frames.mavlink_quat_to_R_e_q([aq.q1, aq.q2, aq.q3, aq.q4])
    assert (R.inv() * ap.nav.R_e_q).magnitude() < math.radians(2.0)
    assert aq.time_boot_ms == pytest.approx(ap.t_s * 1000, abs=25)
    lp = [m for m in msgs if m.get_type() == "LOCAL_POSITION_NED"][-1]
    np.testing.assert_allclose(frames.ned_to_enu([lp.x, lp.y, lp.z]), ap.nav.p_e_m, atol=0.5)
    gp = [m for m in msgs if m.get_type() == "GLOBAL_POSITION_INT"][-1]
    assert gp.relative_alt / 1000 == pytest.approx(ap.nav.p_e_m[2], abs=0.5)


def test_every_command_gets_an_ack_with_the_right_result():
    ap, face = make("px4", "hover")
    run(ap, face, 1.0)
    decode(face)
    assert cmd(face, "gcs", 31999)[0].result == M.MAV_RESULT_UNSUPPORTED
    assert cmd(face, "gcs", M.MAV_CMD_DO_SET_MODE, 1, 6, 0)[0].result == M.MAV_RESULT_DENIED  # no stream
    assert cmd(face, "gcs", M.MAV_CMD_COMPONENT_ARM_DISARM, 1)[0].result == M.MAV_RESULT_ACCEPTED
    assert ap.armed
    assert cmd(face, "gcs", M.MAV_CMD_SET_MESSAGE_INTERVAL, 99999, 1000)[0].result == M.MAV_RESULT_UNSUPPORTED
    assert cmd(face, "gcs", M.MAV_CMD_REQUEST_MESSAGE, float("nan"))[0].result == M.MAV_RESULT_DENIED
    # COMMAND_INT too
    face.on_datagram("gcs", GCS.encode(M.MAVLink_command_int_message(1, 1, 0, M.MAV_CMD_NAV_LAND, 0, 0,
                                                                       0, 0, 0, 0, 0, 0, 0)))
    acks = [m for _, m in decode(face) if m.get_type() == "COMMAND_ACK"]
    assert acks and acks[0].command == M.MAV_CMD_NAV_LAND and acks[0].result == M.MAV_RESULT_ACCEPTED
    assert acks[0].target_system == 255 and acks[0].target_component == 190


def test_set_message_interval_and_request_message():
    ap, face = make()
    run(ap, face, 0.5)
    decode(face)
    assert cmd(face, "api", M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, 5000)[0].result == 0
    assert cmd(face, "api", M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_HIGHRES_IMU, -1)[0].result == 0
    run(ap, face, 1.0, dt=0.005)
    c = Counter((l, m.get_type()) for l, m in decode(face) if m.get_srcSystem() == 1)
    assert 190 <= c[("api", "ATTITUDE_QUATERNION")] <= 201  # 200 Hz on the link that asked
    assert 45 <= c[("gcs", "ATTITUDE_QUATERNION")] <= 51    # the other link unchanged
    assert c[("api", "HIGHRES_IMU")] == 0
    face.on_datagram("api", GCS.encode(M.MAVLink_command_long_message(
        1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0)))
    types = [m.get_type() for _, m in decode(face)]
    assert "AUTOPILOT_VERSION" in types and "COMMAND_ACK" in types


def test_routing_between_links_like_an_autopilot_router():
    ap, face = make()
    run(ap, face, 0.2)
    face.on_datagram("api", COMPANION.encode(M.MAVLink_heartbeat_message(M.MAV_TYPE_ONBOARD_CONTROLLER, 8, 0, 0, 4, 3)))
    face.on_datagram("gcs", GCS.encode(M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, 8, 0, 0, 4, 3)))
    decode(face)
    # a GCS command for the companion (component 191) reaches the API link, and is not ACKed by us
    acks = cmd(face, "gcs", 31010, 1.0, target=(1, 191))
    assert acks == []
    face.on_datagram("gcs", GCS.encode(M.MAVLink_command_long_message(1, 191, 31010, 0, 1, 0, 0, 0, 0, 0, 0)))
    out = decode(face)
    fwd = [(l, m) for l, m in out if m.get_type() == "COMMAND_LONG"]
    assert fwd and all(l == "api" for l, _ in fwd) and fwd[0][1].get_srcSystem() == 255
    # companion broadcasts reach the GCS, unchanged (source 1/191)
    face.on_datagram("api", COMPANION.encode(M.MAVLink_statustext_message(6, b"precland: TRACKING")))
    face.on_datagram("api", COMPANION.encode(M.MAVLink_named_value_float_message(0, b"err_m", 0.4)))
    out = decode(face)
    got = {(l, m.get_type(), m.get_srcComponent()) for l, m in out}
    assert ("gcs", "STATUSTEXT", 191) in got and ("gcs", "NAMED_VALUE_FLOAT", 191) in got
    # the companion's ACK to the GCS goes back to the GCS link
    face.on_datagram("api", COMPANION.encode(M.MAVLink_command_ack_message(31010, 0, 0, 0, 255, 190)))
    assert [(l, m.get_type()) for l, m in decode(face) if m.get_type() == "COMMAND_ACK"] == [("gcs", "COMMAND_ACK")]
    # setpoints addressed to the autopilot are not forwarded
    q = frames.R_e_q_to_mavlink_quat(ap.nav.R_e_q)
    face.on_datagram("api", COMPANION.encode(M.MAVLink_set_attitude_target_message(0, 1, 1, 7, q, 0, 0, 0, 0.5)))
    assert not [m for l, m in decode(face) if m.get_type() == "SET_ATTITUDE_TARGET"]


def test_timesync_answers_requests_with_own_time():
    ap, face = make()
    run(ap, face, 1.0)
    decode(face)
    face.on_datagram("api", COMPANION.encode(M.MAVLink_timesync_message(0, 123456789)))
    ts = [m for _, m in decode(face) if m.get_type() == "TIMESYNC"]
    assert len(ts) == 1 and ts[0].ts1 == 123456789 and ts[0].tc1 == pytest.approx(ap.t_s * 1e9, abs=2e7)


def test_set_attitude_target_via_mavlink_and_bad_ones_counted():
    ap, face = make()
    run(ap, face, 0.5)
    ht = ap.hover_thrust
    q = frames.R_e_q_to_mavlink_quat(ap.nav.R_e_q)
    bad = [
        M.MAVLink_set_attitude_target_message(0, 1, 1, 7, [float("nan"), 0, 0, 0], 0, 0, 0, ht),
        M.MAVLink_set_attitude_target_message(0, 1, 1, 7, [2.0, 0, 0, 0], 0, 0, 0, ht),
        M.MAVLink_set_attitude_target_message(0, 1, 1, 7, [0.0, 0, 0, 0], 0, 0, 0, ht),
        M.MAVLink_set_attitude_target_message(0, 1, 1, 7, q, 0, 0, 0, 3.0),
        M.MAVLink_set_attitude_target_message(0, 1, 1, 7, q, 0, 0, 0, float("inf")),
    ]
    for m in bad:
        face.on_datagram("api", COMPANION.encode(m))
    assert ap.counters.setpoints_rejected == 5 and ap.counters.setpoints_ok == 0
    assert face.counters()["bad_setpoints"] == 5
    for _ in range(10):
        face.on_datagram("api", COMPANION.encode(M.MAVLink_set_attitude_target_message(0, 1, 1, 7, q, 0, 0, 0, ht)))
        run(ap, face, 0.05)
    assert ap.counters.setpoints_ok == 10 and ap.setpoint_stream_ok()
    assert "sp=" in face.status_line() and "bad(" in face.status_line()


def test_garbage_is_counted_never_raised():
    ap, face = make()
    rng = np.random.default_rng(0)
    good = COMPANION.encode(M.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3))
    for i in range(300):
        kind = i % 3
        if kind == 0:
            data = rng.bytes(int(rng.integers(1, 300)))
        elif kind == 1:
            data = good[: int(rng.integers(1, len(good)))]  # truncated
        else:
            b = bytearray(good)
            b[int(rng.integers(0, len(b)))] ^= 0xFF  # bad CRC / header
            data = bytes(b)
        face.on_datagram("api", data)
    run(ap, face, 0.1)
    assert face.counters()["bad_frames"] > 100
    assert any(m.get_type() == "ATTITUDE" for _, m in decode(face))


def test_ardupilot_param_set_guid_options_answers_param_value():
    ap, face = make("ardupilot")
    run(ap, face, 0.2)
    decode(face)
    face.on_datagram("gcs", GCS.encode(M.MAVLink_param_set_message(1, 1, b"GUID_OPTIONS", 8.0, M.MAV_PARAM_TYPE_INT32)))
    pv = [m for _, m in decode(face) if m.get_type() == "PARAM_VALUE"]
    assert len(pv) == 1 and pv[0].param_id == "GUID_OPTIONS" and pv[0].param_value == 8.0
    assert ap.params.guided.options == 8
    face.on_datagram("gcs", GCS.encode(M.MAVLink_param_request_read_message(1, 1, b"GUID_TIMEOUT", -1)))
    pv = [m for _, m in decode(face) if m.get_type() == "PARAM_VALUE"]
    assert pv and pv[0].param_value == pytest.approx(3.0)


def test_ardupilot_angle_max_is_the_lean_limit_in_centidegrees():
    ap, face = make("ardupilot")
    run(ap, face, 0.2)
    decode(face)
    face.on_datagram("api", GCS.encode(M.MAVLink_param_request_read_message(1, 1, b"ANGLE_MAX", -1)))
    pv = [m for _, m in decode(face) if m.get_type() == "PARAM_VALUE"]
    assert pv and pv[0].param_id == "ANGLE_MAX" and pv[0].param_value == pytest.approx(ap.params.hold.max_tilt_deg * 100.0)
    face.on_datagram("gcs", GCS.encode(M.MAVLink_param_set_message(1, 1, b"ANGLE_MAX", 3500.0, M.MAV_PARAM_TYPE_INT16)))
    assert ap.params.hold.max_tilt_deg == pytest.approx(35.0)


def test_px4_set_mode_message_and_do_set_mode_use_px4_encoding():
    ap, face = make("px4")
    run(ap, face, 0.5)
    decode(face)
    # DO_SET_MODE: param2 = main mode, param3 = sub mode (AUTO=4, LAND=6)
    assert cmd(face, "gcs", M.MAV_CMD_DO_SET_MODE, 1, 4, 6)[0].result == 0
    assert ap.mode.name == "AUTO.LAND"
    face.on_datagram("gcs", GCS.encode(M.MAVLink_set_mode_message(1, 1, 50593792)))
    acks = [m for _, m in decode(face) if m.get_type() == "COMMAND_ACK"]
    assert acks and acks[0].command == M.MAVLINK_MSG_ID_SET_MODE and acks[0].result == 0
    assert ap.mode.name == "AUTO.LOITER"


def test_console_pilot_commands():
    ap, face = make("px4")
    run(ap, face, 0.5)
    assert "ACCEPTED" in face.console_command("mode land")
    assert ap.mode.name == "AUTO.LAND" and ap.mode_source == "pilot"
    assert "unknown" in face.console_command("fly me to the moon")
    assert "AUTO.LOITER" in face.console_command("modes")
    assert face.console_command("status").startswith("t=")


def test_raw_sensor_messages_in_ned_frd_and_target_gps_geodetic():
    ap, face = make()
    run(ap, face, 1.0)
    msgs = [(l, m) for l, m in decode(face) if l == "api"]
    assert any(m.get_type() == "HIGHRES_IMU" for _, m in msgs)
    imu = face._msg("HIGHRES_IMU")  # built from the newest reading, as the stream does
    r = ap.latest["ImuReading"]
    assert imu.time_usec == round(r.t_s * 1e6)
    # FLU -> FRD: y and z flip; a hovering vehicle feels ~ -g along FRD z
    assert imu.xacc == pytest.approx(r.accel_q_mps2[0], abs=1e-4)
    assert imu.yacc == pytest.approx(-r.accel_q_mps2[1], abs=1e-4)
    assert imu.zacc == pytest.approx(-r.accel_q_mps2[2], abs=1e-4) and imu.zacc < -8.0
    assert imu.zgyro == pytest.approx(-r.gyro_q_radps[2], abs=1e-5)
    ds = face._msg("DISTANCE_SENSOR")
    rr = ap.latest["RangeReading"]
    if rr.distance_m is None:
        assert ds.current_distance > ds.max_distance  # out of range reads above max, as PX4
    else:
        assert ds.current_distance == round(rr.distance_m * 100)
    assert ds.orientation == M.MAV_SENSOR_ROTATION_PITCH_270
    tg = [m for _, m in msgs if m.get_type() == "GLOBAL_POSITION_INT" and m.get_srcSystem() == 2][-1]
    tr = ap.latest["TargetGpsReading"]
    p = ap.origin.to_enu(tg.lat / 1e7, tg.lon / 1e7, tg.alt / 1000.0)
    np.testing.assert_allclose(p, tr.p_e_m, atol=0.05)
    v_enu = frames.ned_to_enu(np.array([tg.vx, tg.vy, tg.vz]) / 100.0)
    np.testing.assert_allclose(v_enu, tr.v_e_mps, atol=0.01)


def test_crc_valid_random_commands_and_setpoints_never_raise_in_handlers():
    """Random field values (NaN, inf, huge, negative) in well-formed messages: answered or
    ignored, never an exception inside a handler (those would be counted as 'handler')."""
    ap, face = make()
    run(ap, face, 0.5)
    rng = np.random.default_rng(7)
    specials = [float("nan"), float("inf"), -float("inf"), 1e30, -1e30, 0.0, -1.0, 21196.0, 1.0]

    def val():
        return specials[int(rng.integers(len(specials)))] if rng.random() < 0.5 else float(rng.normal(0, 1000))

    cmds = [M.MAV_CMD_COMPONENT_ARM_DISARM, M.MAV_CMD_DO_SET_MODE, M.MAV_CMD_NAV_TAKEOFF, M.MAV_CMD_NAV_LAND,
            M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAV_CMD_REQUEST_MESSAGE, M.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0, 65535]
    n_cmd = 0
    for i in range(600):
        k = i % 4
        if k == 0:
            msg = M.MAVLink_command_long_message(1, 1, cmds[i % len(cmds)], 0, *[val() for _ in range(7)])
            n_cmd += 1
        elif k == 1:
            msg = M.MAVLink_set_attitude_target_message(0, 1, 1, int(rng.integers(0, 256)),
                                                        [val() for _ in range(4)], val(), val(), val(), val())
        elif k == 2:
            msg = M.MAVLink_set_mode_message(1, int(rng.integers(0, 256)), int(rng.integers(0, 2**32)))
        else:
            msg = M.MAVLink_param_set_message(1, 1, b"GUID_TIMEOUT" if i % 8 else b"COM_OF_LOSS_T", val(), 9)
        face.on_datagram("gcs", GCS.encode(msg))
        if i % 50 == 0:
            run(ap, face, 0.02)
    acks = [m for _, m in decode(face) if m.get_type() == "COMMAND_ACK" and m.command != M.MAVLINK_MSG_ID_SET_MODE]
    assert len(acks) == n_cmd  # every command answered
    reasons = face.links["gcs"].codec.stats.by_reason
    assert "handler" not in reasons and "command" not in reasons, reasons
    run(ap, face, 1.0)
    assert any(m.get_type() == "HEARTBEAT" for _, m in decode(face))  # still streaming
    assert 0.05 <= ap.params.offboard.loss_timeout_s <= 60.0  # PARAM_SET clamps to the valid range
