"""The daemon in-process against a fake autopilot + GCS on loopback UDP, with a fake landing core.

The fake autopilot speaks just enough PX4: HEARTBEAT (10 Hz here, so tests are
short), TIMESYNC answers, ATTITUDE_QUATERNION / HIGHRES_IMU / GLOBAL_POSITION_INT
streams, a target vehicle's GLOBAL_POSITION_INT, HOME_POSITION on request and
DO_SET_MODE.  It records every SET_ATTITUDE_TARGET with its arrival time.
"""

from __future__ import annotations

import asyncio
import dataclasses
import time
from typing import Any

import numpy as np
import pytest

from companion.adapters.px4 import AUTO_LOITER, OFFBOARD
from companion.config import CompanionConfig, LinksConfig, StreamsConfig
from companion.daemon import MAV_CMD_USER_1, MAV_CMD_USER_2, MAV_RESULT_CANCELLED, Daemon
from companion.frames import GeoRef
from companion.mavlink_codec import MavCodec, mavlink
from estimation.measurements import FrameMiss, Phase, Setpoint

HOME = GeoRef(47.3977, 8.5456, 488.0)
ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED | mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED


class FakeCore:
    """Stands in for guidance.lander.Lander: records calls, answers fixed setpoints."""

    def __init__(self, cfg: Any, flavour: str) -> None:
        self.flavour = flavour
        self.samples: dict[str, int] = {}
        self.phase = Phase.IDLE
        self.t_abort: float | None = None
        self.abort_reason = ""
        self.detections = 0
        self.steps = 0

    def _n(self, k: str) -> None:
        self.samples[k] = self.samples.get(k, 0) + 1

    def on_attitude(self, s): self._n("attitude")
    def on_imu(self, s): self._n("imu")
    def on_nav(self, s): self._n("nav")
    def on_target_gps(self, s): self._n("target")
    def on_baro(self, s): self._n("baro")
    def on_range(self, s): self._n("range")
    def on_landed_state(self, s): self._n("landed_state")

    def on_frame_detections(self, obs) -> None:
        self.detections += 1

    def attitude_at(self, t):
        return None

    def predict_p_rel_q0(self, t):
        return None

    def can_start(self, t):
        return (True, "ready") if self.samples.get("target") else (False, "no target GPS")

    def start(self, t):
        self.phase = Phase.TRACKING
        return True, "pad in view"

    def abort(self, t, reason):
        if self.phase not in (Phase.IDLE, Phase.ABORT):
            self.phase = Phase.ABORT
            self.t_abort = t
            self.abort_reason = reason

    def step(self, t) -> Setpoint:
        self.steps += 1
        active = not (self.phase == Phase.ABORT and t - self.t_abort > 0.3) and self.phase != Phase.IDLE
        return Setpoint(t_s=t, roll_rad=0.01, pitch_rad=0.02, yaw_rate_radps=0.0, thrust_norm=0.6, phase=self.phase,
                        reason="test", active=active)

    def status(self):
        return {"rel_x_m": 0.1, "rel_y_m": -0.2, "rel_z_m": -3.0, "hover_thrust": 0.5}


class FakeSource:
    def __init__(self, clock) -> None:
        self.clock, self.i = clock, 0

    def read(self, timeout_s: float = 0.5):
        time.sleep(0.03)
        self.i += 1
        return type("Frame", (), {"frame_id": self.i, "t_capture_s": self.clock() - 0.02, "image": None})()

    def close(self) -> None:
        pass


class FakeTracker:
    def process(self, frame, R, pred):
        return FrameMiss(t_capture_s=frame.t_capture_s, frame_id=frame.frame_id)


def fake_camera_factory(cfg, to_local):
    return (lambda: FakeSource(time.monotonic)), FakeTracker


class FakeAutopilot(asyncio.DatagramProtocol):
    def __init__(self, daemon_port: int, *, armed: bool = True, answer_timesync: bool = True) -> None:
        self.dst = ("127.0.0.1", daemon_port)
        self.ap = MavCodec(1, 1)
        self.tgt = MavCodec(2, 1)
        self.gcs = MavCodec(255, 190)
        self.t0 = time.monotonic() - 100.0  # the autopilot booted 100 s ago
        self.armed = armed
        self.answer_timesync = answer_timesync
        self.mode = AUTO_LOITER
        self.attitude_on = True
        self.setpoints: list[tuple[float, Any]] = []
        self.to_gcs: list[Any] = []
        self.mode_cmds: list[tuple[float, float, float]] = []
        self.first_setpoint_s: float | None = None
        self.tr: asyncio.DatagramTransport | None = None

    def now_ms(self) -> int:
        return int((time.monotonic() - self.t0) * 1e3)

    def connection_made(self, transport) -> None:
        self.tr = transport  # type: ignore[assignment]

    def _send(self, codec: MavCodec, msg) -> None:
        if self.tr is not None:
            self.tr.sendto(codec.encode(msg), self.dst)

    def datagram_received(self, data: bytes, addr) -> None:
        t = time.monotonic()
        for m in self.ap.decode_datagram(data):
            ty = m.get_type()
            if ty == "SET_ATTITUDE_TARGET":
                self.setpoints.append((t, m))
                self.first_setpoint_s = self.first_setpoint_s or t
            elif ty == "TIMESYNC" and m.tc1 == 0 and self.answer_timesync:
                self._send(self.ap, mavlink.MAVLink_timesync_message(int((t - self.t0) * 1e9), m.ts1))
            elif ty == "COMMAND_LONG" and m.target_component == 1:
                res = mavlink.MAV_RESULT_ACCEPTED
                if m.command == mavlink.MAV_CMD_DO_SET_MODE:
                    self.mode_cmds.append((t, m.param2, m.param3))
                    new = (int(m.param3) << 24) | (int(m.param2) << 16)
                    if new == OFFBOARD and not self.setpoints:
                        res = mavlink.MAV_RESULT_DENIED  # PX4: no offboard without a stream
                    else:
                        self.mode = new
                elif m.command == mavlink.MAV_CMD_REQUEST_MESSAGE and int(m.param1) == mavlink.MAVLINK_MSG_ID_HOME_POSITION:
                    self._send(self.ap, mavlink.MAVLink_home_position_message(
                        int(HOME.lat_deg * 1e7), int(HOME.lon_deg * 1e7), int(HOME.alt_m * 1e3), 0, 0, 0, [1, 0, 0, 0], 0, 0, 0))
                self._send(self.ap, mavlink.MAVLink_command_ack_message(m.command, res, 0, 0, 1, 191))
            else:
                self.to_gcs.append(m)  # what a router would forward to the GCS

    def heartbeat(self) -> None:
        self._send(self.ap, mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, ARMED if self.armed else mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
            self.mode, 4, 3))

    async def run(self) -> None:
        i = 0
        while True:
            ms = self.now_ms()
            if self.attitude_on:
                self._send(self.ap, mavlink.MAVLink_attitude_quaternion_message(ms, 1, 0, 0, 0, 0, 0, 0, [0, 0, 0, 0]))
            self._send(self.ap, mavlink.MAVLink_highres_imu_message(ms * 1000, 0, 0, -9.81, 0, 0, 0, 0, 0, 0, 1000, 0, 0, 20, 0, 0))
            if i % 5 == 0:
                lat, lon, alt = HOME.to_geodetic(np.array([0.0, 0.0, 8.0]))
                self._send(self.ap, mavlink.MAVLink_global_position_int_message(ms, int(lat * 1e7), int(lon * 1e7), int(alt * 1e3), 8000, 0, 0, 0, 0))
                lat, lon, alt = HOME.to_geodetic(np.array([2.0, 1.0, 0.3]))
                self._send(self.tgt, mavlink.MAVLink_global_position_int_message(ms, int(lat * 1e7), int(lon * 1e7), int(alt * 1e3), 300, 50, 0, 0, 0))
                self.heartbeat()
            i += 1
            await asyncio.sleep(0.02)

    def gcs_command(self, command: int, param2: float = 0.0, target_component: int = 191) -> None:
        self._send(self.gcs, mavlink.MAVLink_command_long_message(1, target_component, command, 0, 0, param2, 0, 0, 0, 0, 0))

    def acks(self) -> list[tuple[int, int, int]]:
        return [(m.command, m.result, m.progress) for m in self.to_gcs if m.get_type() == "COMMAND_ACK" and m.target_system == 255]

    def texts(self) -> list[str]:
        """STATUSTEXT, MAVLink 2 chunks (same id) joined."""
        out: list[str] = []
        last_id = 0
        for m in self.to_gcs:
            if m.get_type() != "STATUSTEXT":
                continue
            if m.id and m.id == last_id:
                out[-1] += m.text
            else:
                out.append(m.text)
            last_id = m.id
        return out


def make_cfg(**kw) -> CompanionConfig:
    cfg = CompanionConfig(links=LinksConfig(autopilot="udpin://127.0.0.1:0"), autopilot="auto",
                          streams=StreamsConfig(check_after_s=1.0), **kw)
    return cfg


async def _scenario(cfg: CompanionConfig, body, *, camera=True, core_factory=FakeCore, **fake_kw) -> tuple[Daemon, FakeAutopilot]:
    if camera:
        cfg = dataclasses.replace(cfg, camera=dataclasses.replace(cfg.camera, source="fake"))
    d = Daemon(cfg, core_factory=core_factory, camera_factory=fake_camera_factory)
    stop = asyncio.Event()
    run = asyncio.ensure_future(d.run(stop))
    while not d.endpoints:
        await asyncio.sleep(0.01)
    loop = asyncio.get_running_loop()
    _, fake = await loop.create_datagram_endpoint(lambda: FakeAutopilot(d.autopilot_link.transport.local_port, **fake_kw),
                                                  local_addr=("127.0.0.1", 0))
    feed = asyncio.ensure_future(fake.run())
    try:
        await body(d, fake)
    finally:
        feed.cancel()
        stop.set()
        await asyncio.wait_for(run, 5)
        await asyncio.sleep(0.1)  # let the fake read the daemon's last datagrams
        fake.tr.close()
    return d, fake


async def wait_for(pred, timeout_s: float = 5.0) -> None:
    t_end = time.monotonic() + timeout_s
    while not pred():
        if time.monotonic() > t_end:
            raise AssertionError("condition not met in time")
        await asyncio.sleep(0.01)


def ready(d: Daemon) -> bool:
    return d.core is not None and all(d.core.samples.get(k) for k in ("target", "attitude", "nav")) and d.camera.stats.frames > 0


def run(coro) -> None:
    asyncio.run(asyncio.wait_for(coro, 30))


def test_start_streams_first_then_offboard_then_accepted() -> None:
    async def body(d: Daemon, fake: FakeAutopilot) -> None:
        await wait_for(lambda: ready(d))
        assert d.flavour == "px4"
        fake.gcs_command(mavlink.MAV_CMD_NAV_LAND, param2=2)
        await wait_for(lambda: len(fake.acks()) >= 2)
        acks = fake.acks()
        assert acks[0] == (mavlink.MAV_CMD_NAV_LAND, mavlink.MAV_RESULT_IN_PROGRESS, 0)
        # once the autopilot shows OFFBOARD: IN_PROGRESS with the phase's progress (TRACKING 60 %)
        assert acks[1] == (mavlink.MAV_CMD_NAV_LAND, mavlink.MAV_RESULT_IN_PROGRESS, 60)
        assert fake.mode == OFFBOARD
        # The OFFBOARD request came only after setpoints had streamed for the warm-up.
        t_mode = fake.mode_cmds[0][0]
        assert t_mode - fake.first_setpoint_s >= 0.4
        n0 = len(fake.setpoints)
        await asyncio.sleep(2.0)
        rate = (len(fake.setpoints) - n0) / 2.0
        assert 35 <= rate <= 55  # the 50 Hz control loop (slack for a loaded 2-core machine, never a burst)
        sp = fake.setpoints[-1][1]
        assert sp.thrust == pytest.approx(0.6) and sp.type_mask == 7
        # The attitude timestamps map onto the autopilot clock through TIMESYNC.
        assert abs(sp.time_boot_ms - fake.now_ms()) < 100
        assert any("landing started" in t for t in fake.texts())
        assert any(m.get_type() == "NAMED_VALUE_FLOAT" for m in fake.to_gcs)
        assert any(m.get_type() == "DEBUG_VECT" and m.name == "PL_REL" for m in fake.to_gcs)
        assert d.camera.stats.frames > 0 and d.core.detections > 0
        assert d.core.samples["attitude"] > 20 and d.core.samples["imu"] > 20 and d.core.samples["nav"] > 2
        # The streams it asked for were checked.
        hb = [m for m in fake.to_gcs if m.get_type() == "HEARTBEAT"]
        assert hb and hb[0].type == mavlink.MAV_TYPE_ONBOARD_CONTROLLER

    run(_scenario(make_cfg(), body))


def test_pilot_mode_change_stops_commanding_within_one_period() -> None:
    async def body(d: Daemon, fake: FakeAutopilot) -> None:
        await wait_for(lambda: ready(d))
        fake.gcs_command(MAV_CMD_USER_1)
        await wait_for(lambda: fake.mode == OFFBOARD and d.adapter.state.value == "ENGAGED")
        await asyncio.sleep(0.3)
        core = d.core
        n_cmds = len(fake.mode_cmds)
        fake.mode = 3 << 16  # POSCTL: the pilot took over
        fake.heartbeat()
        t_hb = time.monotonic()
        await asyncio.sleep(0.5)
        after = [t for t, _ in fake.setpoints if t > t_hb]
        assert all(t - t_hb <= 0.02 + 0.005 for t in after), after  # at most what was already in flight
        assert len(after) <= 1
        assert len(fake.mode_cmds) == n_cmds  # never fights the pilot for the mode
        assert core.phase == Phase.ABORT and "POSCTL" in core.abort_reason
        assert any("pilot has control" in t for t in fake.texts())
        assert not d.landing
        assert fake.acks()[-1] == (MAV_CMD_USER_1, mavlink.MAV_RESULT_FAILED, 0)

    run(_scenario(make_cfg(), body))


def test_gcs_abort_then_hand_back_to_hold() -> None:
    async def body(d: Daemon, fake: FakeAutopilot) -> None:
        await wait_for(lambda: ready(d))
        fake.gcs_command(MAV_CMD_USER_1)
        await wait_for(lambda: fake.mode == OFFBOARD)
        core = d.core
        fake.gcs_command(MAV_CMD_USER_2)
        await wait_for(lambda: (MAV_CMD_USER_2, mavlink.MAV_RESULT_ACCEPTED, 0) in fake.acks())
        assert core.abort_reason == "GCS abort"
        n = len(fake.setpoints)
        await asyncio.sleep(0.1)
        assert len(fake.setpoints) > n  # still commanding: the core climbs / holds first
        await wait_for(lambda: fake.mode == AUTO_LOITER)  # ... then hands back to hold
        assert not d.landing and d.core is not core  # a fresh core for the next landing
        await wait_for(lambda: (MAV_CMD_USER_1, MAV_RESULT_CANCELLED, 0) in fake.acks())
        n = len(fake.setpoints)
        await asyncio.sleep(0.2)
        assert len(fake.setpoints) <= n + 1

    run(_scenario(make_cfg(), body))


def test_stale_attitude_aborts_to_autopilot_hold() -> None:
    async def body(d: Daemon, fake: FakeAutopilot) -> None:
        await wait_for(lambda: ready(d))
        fake.gcs_command(MAV_CMD_USER_1)
        await wait_for(lambda: fake.mode == OFFBOARD)
        core = d.core
        fake.attitude_on = False
        t_off = time.monotonic()
        await wait_for(lambda: fake.mode == AUTO_LOITER, timeout_s=3.0)
        assert time.monotonic() - t_off < d.cfg.stale.attitude_s + 0.4  # + a few periods of slack on a loaded machine
        assert "attitude stale" in core.abort_reason
        # the STATUSTEXT goes out after the mode command, in its own datagram: it may be read a loop pass later
        await wait_for(lambda: any("attitude stale" in t for t in fake.texts()), timeout_s=2.0)

    run(_scenario(make_cfg(), body))


@pytest.mark.parametrize(
    "camera, fake_kw, reason",
    [
        (False, {}, "no camera"),
        (True, {"armed": False}, "not armed"),
        (True, {"answer_timesync": False}, "timesync not converged"),
    ],
)
def test_landing_denied_with_reason(camera: bool, fake_kw: dict, reason: str) -> None:
    async def body(d: Daemon, fake: FakeAutopilot) -> None:
        await wait_for(lambda: d.adapter is not None)
        await asyncio.sleep(1.5)  # long enough for TIMESYNC to converge when it is answered
        fake.gcs_command(mavlink.MAV_CMD_NAV_LAND, param2=2)
        await wait_for(lambda: fake.acks())
        assert fake.acks() == [(mavlink.MAV_CMD_NAV_LAND, mavlink.MAV_RESULT_DENIED, 0)]
        await wait_for(lambda: any(reason in t for t in fake.texts()))
        assert not fake.setpoints and fake.mode == AUTO_LOITER

    run(_scenario(make_cfg(), body, camera=camera, **fake_kw))


def test_plain_nav_land_and_other_targets_are_not_a_precision_landing() -> None:
    async def body(d: Daemon, fake: FakeAutopilot) -> None:
        await wait_for(lambda: ready(d))
        fake.gcs_command(mavlink.MAV_CMD_NAV_LAND, param2=0)
        await wait_for(lambda: fake.acks())
        assert fake.acks() == [(mavlink.MAV_CMD_NAV_LAND, mavlink.MAV_RESULT_DENIED, 0)]
        fake.gcs_command(MAV_CMD_USER_1, target_component=0)  # a broadcast is not for us to act on
        fake.gcs_command(12345)
        await wait_for(lambda: len(fake.acks()) == 2)
        assert fake.acks()[1] == (12345, mavlink.MAV_RESULT_UNSUPPORTED, 0)
        assert not d.landing

    run(_scenario(make_cfg(), body))


def test_flight_record_holds_mavlink_both_ways_and_core_calls(tmp_path) -> None:
    from companion.flight_record import read_events, read_tlog

    async def body(d: Daemon, fake: FakeAutopilot) -> None:
        await wait_for(lambda: ready(d))
        fake.gcs_command(MAV_CMD_USER_1)
        await wait_for(lambda: fake.mode == OFFBOARD)
        await asyncio.sleep(0.5)
        fake.gcs_command(MAV_CMD_USER_2)
        await wait_for(lambda: not d.landing)

    cfg = dataclasses.replace(make_cfg(), record_dir=str(tmp_path))
    run(_scenario(cfg, body))
    (rec,) = sorted(p for p in tmp_path.iterdir() if p.name.startswith("landing-"))[:1]
    msgs = read_tlog(rec / "flight.tlog")
    types_out = {m.get_type() for _, m in msgs if m.get_srcComponent() == 191}
    types_in = {m.get_type() for _, m in msgs if m.get_srcComponent() != 191}
    assert {"SET_ATTITUDE_TARGET", "HEARTBEAT", "COMMAND_ACK", "STATUSTEXT", "TIMESYNC"} <= types_out
    assert {"ATTITUDE_QUATERNION", "HIGHRES_IMU", "COMMAND_LONG", "HEARTBEAT"} <= types_in
    kinds = [e["kind"] for e in read_events(rec)]
    assert kinds[0] == "header" and {"sample", "detection", "command", "setpoint"} <= set(kinds)
    ev = [e for e in read_events(rec) if e["kind"] == "event"]
    assert any(e["name"] == "thrust_mode" and e["mode"] == "thrust" for e in ev)
    assert any(e["name"] == "landing_end" for e in ev)


def test_direct_gcs_link_gets_acks_and_statustext() -> None:
    import socket as _s

    async def body(d: Daemon, fake: FakeAutopilot) -> None:
        await wait_for(lambda: d.adapter is not None and len(d.endpoints) == 2)
        gcs_port = d.endpoints[1].transport.local_port
        sock = _s.socket(_s.AF_INET, _s.SOCK_DGRAM)
        sock.bind(("127.0.0.1", 0))
        sock.setblocking(False)
        codec = MavCodec(255, 190)
        sock.sendto(codec.encode(mavlink.MAVLink_command_long_message(1, 191, mavlink.MAV_CMD_NAV_LAND, 0, 0, 2, 0, 0, 0, 0, 0)),
                    ("127.0.0.1", gcs_port))
        got: list = []

        def have_ack() -> bool:
            try:
                while True:
                    got.extend(codec.decode_datagram(sock.recv(4096)))
            except BlockingIOError:
                pass
            return any(m.get_type() == "COMMAND_ACK" for m in got)

        await wait_for(have_ack)
        ack = next(m for m in got if m.get_type() == "COMMAND_ACK")
        assert (ack.command, ack.result, ack.target_system) == (mavlink.MAV_CMD_NAV_LAND, mavlink.MAV_RESULT_DENIED, 255)
        await wait_for(lambda: have_ack() and any(m.get_type() == "STATUSTEXT" and "denied" in m.text for m in got))
        sock.close()

    cfg = dataclasses.replace(make_cfg(), links=LinksConfig(autopilot="udpin://127.0.0.1:0", gcs="udpin://127.0.0.1:0"))
    run(_scenario(cfg, body, camera=False))


def test_idle_cores_rotate_and_idle_records_are_deleted(tmp_path) -> None:
    async def body(d: Daemon, fake: FakeAutopilot) -> None:
        await wait_for(lambda: d.core is not None)
        first = d.core
        d._core_created_s -= 1000.0  # pretend it has idled for long
        await wait_for(lambda: d.core is not first, timeout_s=3.0)
        await wait_for(lambda: len(list(tmp_path.glob("landing-*"))) == 1)  # the idle record is gone

    cfg = dataclasses.replace(make_cfg(), record_dir=str(tmp_path))
    run(_scenario(cfg, body))
    assert list(tmp_path.glob("landing-*")) == []  # shut down idle: nothing kept


def test_baro_from_scaled_pressure_when_no_altitude_stream() -> None:
    async def body(d: Daemon, fake: FakeAutopilot) -> None:
        await wait_for(lambda: ready(d))
        assert not d.core.samples.get("baro")  # the fake sends no ALTITUDE
        baro: list = []
        orig = d.core.on_baro
        d.core.on_baro = lambda s: (baro.append(s), orig(s))
        p_ref = 1013.0
        for h in (8.0, 8.0, 9.0):  # the fake's GLOBAL_POSITION_INT says 8 m above home
            p = p_ref * (1.0 - h * 0.0065 / 288.15) ** 5.25588
            fake._send(fake.ap, mavlink.MAVLink_scaled_pressure_message(fake.now_ms(), p, 0.0, 2000, 0))
            await asyncio.sleep(0.05)
        await wait_for(lambda: len(baro) == 3)
        assert [round(s.alt_m, 2) for s in baro] == [8.0, 8.0, 9.0]
        assert d._p_ref_hpa == pytest.approx(p_ref, abs=0.01)  # home-level pressure recovered from the first sample

    run(_scenario(make_cfg(), body))


def test_clean_stop_mid_landing_hands_the_vehicle_to_hold() -> None:
    holder: dict = {}

    async def body(d: Daemon, fake: FakeAutopilot) -> None:
        await wait_for(lambda: ready(d))
        fake.gcs_command(MAV_CMD_USER_1)
        await wait_for(lambda: fake.mode == OFFBOARD)
        holder["fake"] = fake  # _scenario stops the daemon (SIGTERM's path) right after this body

    async def main() -> None:
        await _scenario(make_cfg(), body)
        fake = holder["fake"]
        assert fake.mode_cmds[-1][1:] == (4.0, 3.0)  # AUTO.LOITER asked on the way out
        assert any("daemon stopping" in t for t in fake.texts())

    run(main())


def test_future_stamped_attitude_is_dropped_and_later_samples_still_reach_the_core() -> None:
    # One corrupt time_boot_ms (an hour ahead) must not reach the core: its filters only
    # move forward, so it would make them refuse every later, correctly stamped sample.
    async def body(d: Daemon, fake: FakeAutopilot) -> None:
        await wait_for(lambda: ready(d))
        seen: list = []
        orig = d.core.on_attitude
        d.core.on_attitude = lambda s: (seen.append(s.t_s), orig(s))
        fake._send(fake.ap, mavlink.MAVLink_attitude_quaternion_message(fake.now_ms() + 3_600_000, 1, 0, 0, 0, 0, 0, 0))
        await wait_for(lambda: d.counters.future_samples >= 1)
        n = len(seen)
        await wait_for(lambda: len(seen) > n + 3)  # the fake's normal stream keeps arriving
        assert max(seen) < time.monotonic() + 0.2

    run(_scenario(make_cfg(), body))


def test_nan_command_parameters_are_denied_not_raised() -> None:
    async def body(d: Daemon, fake: FakeAutopilot) -> None:
        await wait_for(lambda: ready(d))
        fake.gcs_command(mavlink.MAV_CMD_NAV_LAND, param2=float("nan"))
        await wait_for(lambda: fake.acks())
        assert fake.acks() == [(mavlink.MAV_CMD_NAV_LAND, mavlink.MAV_RESULT_DENIED, 0)]
        assert not d.landing

    run(_scenario(make_cfg(), body))


def test_status_wire_carries_phase_height_error_and_a_periodic_reason() -> None:
    """Issue 14 (6): the fixed status set of companion/status_wire.py, not the first 16 status keys cut
    to 10 characters; the phase and its reason reach a GCS even when the phase does not change."""
    from companion import status_wire

    class StatusCore(FakeCore):
        transitions = [(0.0, Phase.IDLE, Phase.TRACKING, "pad in view at start")]

        def status(self):
            return {"phase_time_s": 4.2, "height_m": 2.41, "horiz_err_m": 0.18, "rel_accepted": 312.0,
                    "rel_rejected": 4.0, "pad_seen_age_s": 0.05, "thrust_norm": 0.6, "wind_x_mps": 3.0,
                    "wind_y_mps": 4.0, "dist_to_target_m": float("nan"), "rel_x_m": 0.1, "rel_y_m": -0.2,
                    "rel_z_m": -3.0, "a_very_long_status_key_nobody_reads": 1.0}

    async def body(d: Daemon, fake: FakeAutopilot) -> None:
        await wait_for(lambda: ready(d))
        # idle: the reason is why a landing can or cannot start now
        await wait_for(lambda: any(t.startswith("precland status: IDLE: ") for t in fake.texts()), 4.0)
        fake.gcs_command(mavlink.MAV_CMD_NAV_LAND, param2=2)
        await wait_for(lambda: any(t == "precland status: TRACKING: pad in view at start" for t in fake.texts()), 4.0)
        await asyncio.sleep(0.5)

    _, fake = asyncio.run(asyncio.wait_for(_scenario(make_cfg(), body, core_factory=StatusCore), 30))
    nvf = {m.name: m.value for m in fake.to_gcs if m.get_type() == "NAMED_VALUE_FLOAT"}
    assert set(nvf) <= {f.wire for f in status_wire.FIELDS}  # only the table's names, never a cut key
    assert nvf["PL_PHASE"] == status_wire.PHASES.index("TRACKING")
    assert nvf["PL_HGT"] == pytest.approx(2.41) and nvf["PL_HSRC"] == status_wire.HEIGHT_FROM_VISION
    assert nvf["PL_HERR"] == pytest.approx(0.18) and nvf["PL_T_PHASE"] == pytest.approx(4.2)
    assert nvf["PL_WIND"] == pytest.approx(5.0) and nvf["PL_FIX_REJ"] == 4
    assert "PL_DIST" not in nvf  # NaN: not known now, so not sent (never a 0)
    texts = [m for m in fake.to_gcs if m.get_type() == "STATUSTEXT" and m.text.startswith("precland status: ")]
    assert texts and all(m.severity == mavlink.MAV_SEVERITY_DEBUG for m in texts)
    assert any(m.get_type() == "DEBUG_VECT" and m.name == "PL_REL" for m in fake.to_gcs)

