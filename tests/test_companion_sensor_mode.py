"""Sensor mode of the daemon (companion/sensor_mode.py): observation -> LANDING_TARGET, clocks, config."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from companion import landing_target as lt
from companion.config import CompanionConfig, load_companion_config
from companion.daemon import Daemon
from companion.mavlink_codec import MavCodec
from companion.sensor_mode import SENSOR_LOCAL_POSITION_HZ, LandingTargetSender, SensorConfig
from config.loader import ConfigError
from estimation.measurements import FrameMiss, PadObservation

R_NORTH = Rotation.from_euler("z", 90, degrees=True)  # ENU yaw 90: nose north


def _obs(t: float, p_q0=(1.0, 0.0, -5.0)) -> PadObservation:
    return PadObservation(t, np.array(p_q0), np.eye(3) * 1e-4, Rotation.identity(), 1, 7)


def _sender(cfg: SensorConfig = SensorConfig(), offset_s: float = 1000.0):
    sent: list = []
    s = LandingTargetSender(cfg, sent.append, lambda t: t + offset_s)
    return s, sent


def test_px4_local_ned_uses_the_position_at_capture_and_our_clock() -> None:
    s, sent = _sender()
    s.on_local_position(10.0, np.array([0.0, 0.0, -5.0]))
    s.on_local_position(10.1, np.array([1.0, 0.0, -5.0]))  # moving north at 10 m/s
    assert s.on_observation("px4", _obs(10.05), R_NORTH)
    m = lt.from_message(MavCodec(1, 1).decode_datagram(MavCodec(1, 191).encode(sent[0]))[0])
    assert m.frame == lt.MAV_FRAME_LOCAL_NED and m.position_valid
    np.testing.assert_allclose(m.xyz_m, [0.5 + 1.0, 0.0, 0.0], atol=1e-5)  # vehicle at capture + 1 m ahead
    assert m.time_usec == 10_050_000  # the companion's clock: PX4's sync_stamp adds its own offset


def test_ardupilot_gets_the_autopilot_clock_and_body_frd() -> None:
    s, sent = _sender()
    assert s.on_observation("ardupilot", _obs(10.0), R_NORTH)
    assert sent[0].time_usec == int((10.0 + 1000.0) * 1e6)
    assert sent[0].frame == lt.MAV_FRAME_BODY_FRD and sent[0].position_valid == 1
    assert sent[0].x == pytest.approx(1.0) and sent[0].z == pytest.approx(5.0)


def test_nothing_sent_without_what_the_form_needs() -> None:
    s, sent = _sender()
    assert not s.on_observation("px4", _obs(3.0), R_NORTH)  # no LOCAL_POSITION_NED yet
    assert s.stats.no_position == 1
    assert not s.on_observation("px4", FrameMiss(3.0, 1), R_NORTH)
    assert not s.on_observation("ardupilot", _obs(3.0), None)
    assert s.stats.no_attitude == 1
    s2, sent2 = LandingTargetSender(SensorConfig(), [].append, lambda t: None), []
    assert not s2.on_observation("ardupilot", _obs(3.0), R_NORTH) and s2.stats.no_timesync == 1
    assert sent == []


def test_px4_angles_form_follows_ltest_sens_rot() -> None:
    s, sent = _sender(SensorConfig(px4_form="angles", px4_ltest_sens_rot=0))
    assert s.on_observation("px4", _obs(1.0), R_NORTH)
    assert sent[0].position_valid == 0 and sent[0].angle_x == pytest.approx(0.2) and sent[0].angle_y == pytest.approx(0.0)


def test_config_mode_and_sensor_keys(tmp_path) -> None:
    assert CompanionConfig().mode == "pilot"
    f = tmp_path / "c.yaml"
    f.write_text("mode: sensor\nsensor: {px4_form: angles, px4_ltest_sens_rot: 0}\n")
    cfg = load_companion_config(f)
    assert cfg.mode == "sensor" and cfg.sensor.px4_form == "angles" and cfg.sensor.px4_ltest_sens_rot == 0
    f.write_text("mode: sensor\nsensor: {px4_form: radians}\n")
    with pytest.raises(ConfigError) as e:
        load_companion_config(f)
    assert "px4_form" in str(e.value)


def test_daemon_in_sensor_mode_asks_for_local_position_and_wires_the_sender() -> None:
    d = Daemon(CompanionConfig(mode="sensor"))
    assert d.sensor is not None and d.cfg.streams.local_position_ned_hz == SENSOR_LOCAL_POSITION_HZ
    assert "LOCAL_POSITION_NED" in d._handlers
    p = Daemon(CompanionConfig())
    assert p.sensor is None and p.cfg.streams.local_position_ned_hz == 0 and "LOCAL_POSITION_NED" not in p._handlers
