"""Adapter mode logic against a fake link: stream first, mode switch, pilot takeover, GUID_OPTIONS."""

from __future__ import annotations

from companion.adapters import AdapterState, ArduPilotAdapter, PX4Adapter, flavour_from_heartbeat, make_adapter
from companion.adapters.px4 import AUTO_LOITER, OFFBOARD
from companion.mavlink_codec import mavlink

ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED | mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED


def hb(custom_mode: int, autopilot: int = mavlink.MAV_AUTOPILOT_PX4, base_mode: int = ARMED):
    return mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_QUADROTOR, autopilot, base_mode, custom_mode, 4, 3)


def ack(result: int, command: int = mavlink.MAV_CMD_DO_SET_MODE):
    return mavlink.MAVLink_command_ack_message(command, result, 0, 0, 1, 191)


class Link:
    def __init__(self) -> None:
        self.sent: list = []

    def __call__(self, msg) -> bool:
        self.sent.append(msg)
        return True

    def commands(self) -> list:
        return [m for m in self.sent if m.get_type() == "COMMAND_LONG"]


def test_flavour_from_heartbeat() -> None:
    assert flavour_from_heartbeat(hb(0)) == "px4"
    assert flavour_from_heartbeat(hb(0, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA)) == "ardupilot"
    assert flavour_from_heartbeat(hb(0, mavlink.MAV_AUTOPILOT_GENERIC)) is None
    assert isinstance(make_adapter("px4", send=Link()), PX4Adapter)


def test_px4_streams_before_asking_for_offboard_then_engages() -> None:
    link = Link()
    ad = PX4Adapter(link, warmup_s=0.5, retry_s=1.0)
    ad.on_heartbeat(hb(AUTO_LOITER), 0.0)
    assert ad.armed and ad.mode_name(ad.custom_mode) == "AUTO.LOITER"
    ad.engage(10.0)
    assert ad.commanding  # setpoints stream from the start ...
    for i in range(25):  # ... but the mode request waits for the warm-up
        ad.tick(10.0 + i * 0.02)
    assert link.commands() == []
    ad.tick(10.5)
    (cmd,) = link.commands()
    assert cmd.command == mavlink.MAV_CMD_DO_SET_MODE and (cmd.param1, cmd.param2, cmd.param3) == (1.0, 6.0, 0.0)
    ad.on_command_ack(ack(mavlink.MAV_RESULT_ACCEPTED), 10.52)
    ad.on_heartbeat(hb(AUTO_LOITER), 10.6)  # a heartbeat from before the switch is not a takeover
    assert ad.state == AdapterState.ENGAGING
    ad.tick(11.51)  # retried once per second while not confirmed
    assert len(link.commands()) == 2
    assert ad.on_heartbeat(hb(OFFBOARD), 11.6) is None
    assert ad.state == AdapterState.ENGAGED and ad.commanding


def test_px4_pilot_mode_change_stops_commanding_at_once() -> None:
    link = Link()
    ad = PX4Adapter(link)
    ad.engage(0.0)
    ad.on_heartbeat(hb(OFFBOARD), 0.1)
    reason = ad.on_heartbeat(hb(3 << 16), 5.0)  # POSCTL
    assert reason is not None and "POSCTL" in reason
    assert ad.state == AdapterState.LOST and not ad.commanding
    n = len(link.sent)
    ad.release(5.0, to_hold=False)  # the pilot has it: we must not ask for any mode
    assert len(link.sent) == n


def test_px4_denied_offboard_fails_and_release_asks_for_hold() -> None:
    link = Link()
    ad = PX4Adapter(link, warmup_s=0.0)
    ad.engage(0.0)
    ad.tick(0.0)
    ad.on_command_ack(ack(mavlink.MAV_RESULT_DENIED), 0.01)
    assert ad.state == AdapterState.FAILED and "DENIED" in ad.reason and not ad.commanding
    ad.release(0.1, to_hold=True)
    last = link.commands()[-1]
    assert (last.param2, last.param3) == (4.0, 3.0)  # AUTO.LOITER


def test_mode_timeout_fails() -> None:
    ad = PX4Adapter(Link(), warmup_s=0.5, mode_timeout_s=2.0)
    ad.engage(0.0)
    for i in range(200):
        ad.tick(i * 0.02)
    assert ad.state == AdapterState.FAILED and "did not enter OFFBOARD" in ad.reason


def pv(value: float):
    return mavlink.MAVLink_param_value_message(b"GUID_OPTIONS", value, mavlink.MAV_PARAM_TYPE_INT32, 1, 0)


def angle_max(cd: float):
    return mavlink.MAVLink_param_value_message(b"ANGLE_MAX", cd, mavlink.MAV_PARAM_TYPE_INT16, 1, 0)


def test_ardupilot_sets_guid_options_bit3_and_verifies() -> None:
    link = Link()
    ad = ArduPilotAdapter(link, target_system=1, target_component=1)
    assert ad.ready()[0] is False and ad.thrust_mode == "climb_rate"
    ad.prepare(0.0)
    assert link.sent[-1].get_type() == "PARAM_REQUEST_READ"
    ad.on_param_value(angle_max(3000.0), 0.05)
    ad.on_param_value(pv(1.0), 0.1)  # bit 0 set by the user: keep it, add bit 3
    s = link.sent[-1]
    assert s.get_type() == "PARAM_SET" and s.param_id == "GUID_OPTIONS" and int(s.param_value) == 9
    assert not ad.ready()[0]
    ad.on_param_value(pv(9.0), 0.2)
    assert ad.ready() == (True, "") and ad.thrust_mode == "thrust"


def test_ardupilot_without_confirmation_falls_back_to_climb_rate() -> None:
    link = Link()
    ad = ArduPilotAdapter(link, param_tries=3, param_retry_s=1.0)
    for i in range(10):
        ad.prepare(float(i))
    reads = [m.param_id for m in link.sent if m.get_type() == "PARAM_REQUEST_READ"]
    assert reads.count("GUID_OPTIONS") == 3 and reads.count("ANGLE_MAX") == 3
    # neither answered: ready, with climb-rate thrust and no known lean limit (both logged)
    assert ad.ready()[0] and ad.thrust_mode == "climb_rate" and ad.lean_limit_deg is None


def test_ardupilot_reads_angle_max_and_waits_for_it() -> None:
    link = Link()
    ad = ArduPilotAdapter(link, use_thrust=False)
    assert ad.ready() == (False, "ANGLE_MAX not yet read from the autopilot")
    ad.prepare(0.0)
    assert link.sent[-1].get_type() == "PARAM_REQUEST_READ" and link.sent[-1].param_id == "ANGLE_MAX"
    ad.on_param_value(angle_max(float("nan")), 0.1)  # garbage: ignored, still waiting
    assert ad.lean_limit_deg is None and not ad.ready()[0]
    ad.on_param_value(angle_max(4500.0), 0.2)
    assert ad.lean_limit_deg == 45.0 and ad.ready() == (True, "")
    n = len(link.sent)
    ad.prepare(5.0)  # known: not asked again
    assert len(link.sent) == n
    assert PX4Adapter(Link()).lean_limit_deg is None


def guid_timeout(s: float):
    return mavlink.MAVLink_param_value_message(b"GUID_TIMEOUT", s, mavlink.MAV_PARAM_TYPE_REAL32, 1, 0)


def _answered_angle_and_thrust(link: Link, **kw) -> ArduPilotAdapter:
    ad = ArduPilotAdapter(link, target_system=1, target_component=1, **kw)
    ad.prepare(0.0)
    ad.on_param_value(angle_max(3000.0), 0.05)
    ad.on_param_value(pv(8.0), 0.05)
    return ad


def test_ardupilot_lowers_a_long_guid_timeout_and_waits_for_the_new_value() -> None:
    """ArduPilot's default GUID_TIMEOUT (3 s) flies a dead companion's last thrust that long: the
    adapter lowers it to ardupilot.max_guid_timeout_s and is not ready until the autopilot shows it."""
    link = Link()
    ad = _answered_angle_and_thrust(link, max_guid_timeout_s=1.0)
    assert [m.param_id for m in link.sent if m.get_type() == "PARAM_REQUEST_READ"].count("GUID_TIMEOUT") == 1
    assert ad.ready() == (False, "GUID_TIMEOUT not yet confirmed at or below 1 s (ardupilot.max_guid_timeout_s)")
    ad.on_param_value(guid_timeout(3.0), 0.1)
    s = link.sent[-1]
    assert s.get_type() == "PARAM_SET" and s.param_id == "GUID_TIMEOUT" and s.param_value == 1.0
    assert s.param_type == mavlink.MAV_PARAM_TYPE_REAL32
    assert not ad.ready()[0]
    ad.prepare(0.5)  # within the retry interval: not sent again
    assert link.sent[-1] is s
    ad.prepare(1.2)  # no answer yet: the set is retried, not a read
    assert link.sent[-1].get_type() == "PARAM_SET" and link.sent[-1].param_id == "GUID_TIMEOUT"
    ad.on_param_value(guid_timeout(1.0), 1.3)
    assert ad.ready() == (True, "") and ad.guid_timeout_s == 1.0
    n = len(link.sent)
    ad.prepare(5.0)
    assert len(link.sent) == n  # confirmed: left alone


def test_ardupilot_keeps_a_short_guid_timeout_and_can_be_told_to_leave_it_alone() -> None:
    link = Link()
    ad = _answered_angle_and_thrust(link, max_guid_timeout_s=1.0)
    ad.on_param_value(guid_timeout(0.30000001), 0.1)  # float32 on the wire
    assert ad.ready() == (True, "")
    assert not [m for m in link.sent if m.get_type() == "PARAM_SET" and m.param_id == "GUID_TIMEOUT"]
    link = Link()
    ad = _answered_angle_and_thrust(link, max_guid_timeout_s=None)
    assert ad.ready() == (True, "")
    assert not [m for m in link.sent if m.param_id == "GUID_TIMEOUT"]


def test_ardupilot_that_never_takes_the_guid_timeout_goes_on_with_a_warning(caplog) -> None:
    link = Link()
    ad = ArduPilotAdapter(link, use_thrust=False, max_guid_timeout_s=1.0, param_tries=3, param_retry_s=1.0)
    ad.on_param_value(angle_max(3000.0), 0.0)
    ad.on_param_value(guid_timeout(float("nan")), 0.0)  # garbage: ignored
    assert ad.guid_timeout_s is None
    ad.on_param_value(guid_timeout(3.0), 0.0)  # the first set goes out here
    for i in range(1, 10):
        ad.prepare(float(i))
        ad.on_param_value(guid_timeout(3.0), float(i) + 0.1)  # the autopilot keeps saying 3 s
    sets = [m for m in link.sent if m.get_type() == "PARAM_SET" and m.param_id == "GUID_TIMEOUT"]
    assert len(sets) == 3  # the budget: replies with the old value do not buy more sends
    assert ad.ready() == (True, "") and ad.guid_timeout_s == 3.0
    assert any("GUID_TIMEOUT not confirmed" in r.getMessage() and "3 s" in r.getMessage() for r in caplog.records)


def test_ardupilot_guid_timeout_that_answers_only_after_the_reads_gave_up_still_gets_lowered() -> None:
    """The reads and the sets have their own tries: a value that comes after 5 unanswered reads is
    still lowered, and the adapter waits for it again (the review's finding: it called itself ready
    on a 3 s GUID_TIMEOUT it had never tried to set)."""
    link = Link()
    ad = ArduPilotAdapter(link, use_thrust=False, max_guid_timeout_s=1.0, param_tries=5, param_retry_s=1.0)
    ad.on_param_value(angle_max(3000.0), 0.0)
    for i in range(8):
        ad.prepare(float(i))
    assert ad.ready()[0]  # gave up reading: goes on, with the warning
    ad.on_param_value(guid_timeout(3.0), 8.5)  # the autopilot answers at last
    s = link.sent[-1]
    assert s.get_type() == "PARAM_SET" and s.param_id == "GUID_TIMEOUT" and s.param_value == 1.0
    assert not ad.ready()[0]
    ad.on_param_value(guid_timeout(1.0), 8.6)
    assert ad.ready() == (True, "")


def test_daemon_refuses_a_lander_that_leans_further_than_angle_max() -> None:
    from types import SimpleNamespace

    from companion.daemon import lean_limit_reason

    core = SimpleNamespace(cfg=SimpleNamespace(vehicle=SimpleNamespace(max_tilt_deg=40.0)))
    why = lean_limit_reason(30.0, core)
    assert "vehicle.max_tilt_deg 40 deg" in why and "lean limit 30 deg" in why and "ANGLE_MAX" in why
    assert lean_limit_reason(45.0, core) == "" and lean_limit_reason(40.0, core) == ""
    assert lean_limit_reason(None, core) == "" and lean_limit_reason(30.0, None) == ""


def test_ardupilot_guided_nogps_and_takeover() -> None:
    link = Link()
    ad = ArduPilotAdapter(link, use_thrust=False, warmup_s=0.0)
    ad.on_heartbeat(hb(5, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA), 0.0)
    ad.engage(1.0)
    ad.tick(1.0)
    assert link.commands()[-1].param2 == 20.0
    ad.on_heartbeat(hb(20, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA), 1.5)
    assert ad.state == AdapterState.ENGAGED
    assert "STABILIZE" in ad.on_heartbeat(hb(0, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA), 3.0)


def test_hand_back_hold_request_is_re_sent_until_the_autopilot_shows_another_mode() -> None:
    from companion.adapters.base import HOLD_FOLLOW_UP_S

    link = Link()
    ad = PX4Adapter(link, warmup_s=0.0, retry_s=1.0)
    ad.engage(0.0)
    ad.on_heartbeat(hb(OFFBOARD), 0.5)
    assert ad.state == AdapterState.ENGAGED
    ad.release(1.0, to_hold=True)  # this request is lost (the link is down)
    n0 = len(link.commands())
    for k in range(1, 40):  # 50 Hz follow-up calls over 0.8 s: no re-send before retry_s
        ad.follow_up(1.0 + 0.02 * k)
    assert len(link.commands()) == n0
    ad.follow_up(2.05)
    ad.follow_up(3.1)
    assert len(link.commands()) == n0 + 2 and ad.hold_resends == 2
    last = link.commands()[-1]
    assert (last.param2, last.param3) == (4.0, 3.0)  # AUTO.LOITER again
    ad.on_heartbeat(hb(AUTO_LOITER), 3.2)  # it got there: no more requests
    ad.follow_up(5.0)
    assert len(link.commands()) == n0 + 2


def test_hand_back_follow_up_never_fights_a_pilot_mode_and_gives_up() -> None:
    from companion.adapters.base import HOLD_FOLLOW_UP_S

    link = Link()
    ad = PX4Adapter(link, warmup_s=0.0, retry_s=1.0)
    ad.engage(0.0)
    ad.on_heartbeat(hb(OFFBOARD), 0.5)
    ad.release(1.0, to_hold=True)
    ad.on_heartbeat(hb(0x00030000), 1.5)  # the pilot chose another mode (POSCTL)
    n0 = len(link.commands())
    ad.follow_up(3.0)
    assert len(link.commands()) == n0
    ad2 = PX4Adapter(Link(), warmup_s=0.0, retry_s=1.0)
    ad2.engage(0.0)
    ad2.on_heartbeat(hb(OFFBOARD), 0.5)
    ad2.release(1.0, to_hold=True)
    t = 1.0
    while t < 1.0 + HOLD_FOLLOW_UP_S + 5.0:
        t += 0.5
        ad2.follow_up(t)
    assert ad2.hold_resends <= HOLD_FOLLOW_UP_S + 1  # bounded: it gives up after HOLD_FOLLOW_UP_S


def test_the_daemon_tells_its_core_whether_the_autopilot_flies_its_thrust() -> None:
    """companion/session.py: ArduPilot's climb-rate reading (GUID_OPTIONS bit 3 not confirmed) turns
    the core's thrust-based impact evidence off; a core without the method (a fake) is left alone."""
    from types import SimpleNamespace

    from companion.session import LandingSession

    told: list[bool] = []
    core = SimpleNamespace(set_thrust_flown=told.append)
    for mode, flown in (("climb_rate", False), ("thrust", True)):
        s = SimpleNamespace(adapter=SimpleNamespace(thrust_mode=mode), recorder=None, core=core)
        LandingSession._record_thrust_mode(s, 0.0)  # type: ignore[arg-type]
        assert told[-1] is flown and s._thrust_mode_recorded == mode
    s = SimpleNamespace(adapter=SimpleNamespace(thrust_mode="thrust"), recorder=None, core=SimpleNamespace())
    LandingSession._record_thrust_mode(s, 0.0)  # type: ignore[arg-type]  # no method: no error
