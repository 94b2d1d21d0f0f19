"""End to end: `python -m sitl` + `python -m companion` + `scripts/gcs` as separate processes on loopback UDP.

Real time, so each test is short: the `e2e_arc` world starts holding at 6 m
close to a target driving a slow arc, with wind and Dryden gusts.  Free ports
everywhere; every child is killed by the context managers even on failure.
"""

from __future__ import annotations

import os
import random
import signal
import socket
import threading
import time
from pathlib import Path

import pytest

from companion import procs
from companion.mavlink_codec import MavCodec, mavlink
from e2e_util import LAND_TIMEOUT_S, assert_landed_on_pad, land, sitl_alt, sitl_mode, wait_phase, world

# One worker runs all real-time worlds one after another: two at once on 2 cores starve each other.
pytestmark = [pytest.mark.e2e, pytest.mark.timeout(240), pytest.mark.xdist_group("e2e_realtime")]


def _garbage_sender(port: int, stop: threading.Event, counts: dict[str, int]) -> None:
    """Random bytes, truncated frames and mutated (bit-flipped) real frames into the daemon's port."""
    rng = random.Random(42)
    codec = MavCodec(1, 1)
    good = [
        codec.encode(mavlink.MAVLink_attitude_quaternion_message(1000, 1, 0, 0, 0, 0, 0, 0, [0, 0, 0, 0])),
        codec.encode(mavlink.MAVLink_heartbeat_message(2, 12, 0x91, 393216, 4, 3)),
        codec.encode(mavlink.MAVLink_command_long_message(1, 191, 31011, 0, 0, 0, 0, 0, 0, 0, 0)),  # an abort, mutated
    ]
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    while not stop.is_set():
        kind = rng.randrange(3)
        if kind == 0:
            data = os.urandom(rng.randrange(1, 300))
        elif kind == 1:
            g = rng.choice(good)
            data = g[: rng.randrange(1, len(g))]
        else:
            b = bytearray(rng.choice(good))
            for k in rng.sample(range(len(b)), rng.randrange(1, 4)):  # distinct bytes: always really mutated
                b[k] ^= 1 << rng.randrange(8)
            data = bytes(b)
        try:
            s.sendto(data, ("127.0.0.1", port))
            counts["sent"] += 1
        except OSError:
            pass
        stop.wait(0.004)  # ~250 datagrams/s, more than the real traffic
    s.close()


def test_px4_lands_on_moving_pad_under_garbage(tmp_path: Path) -> None:
    """PX4 flavour, target on an arc, wind + gusts; random / truncated / mutated MAVLink into the
    daemon's port for the whole landing: it still lands on the pad."""
    with world(tmp_path, "px4") as (ports, sitl, comp):
        land(ports, comp)
        stop, counts = threading.Event(), {"sent": 0}
        th = threading.Thread(target=_garbage_sender, args=(ports.offboard, stop, counts), daemon=True)
        th.start()
        try:
            td = procs.touchdown_of(sitl, LAND_TIMEOUT_S)
        finally:
            stop.set()
            th.join(2)
        assert counts["sent"] > 1000
        assert_landed_on_pad(td)
        assert comp.alive, "the daemon died under garbage"
        assert wait_phase(comp, "landed", 10.0)


def test_ardupilot_lands_on_moving_pad(tmp_path: Path) -> None:
    with world(tmp_path, "ardupilot") as (ports, sitl, comp):
        land(ports, comp)
        td = procs.touchdown_of(sitl, LAND_TIMEOUT_S)
        assert_landed_on_pad(td)
        assert any("GUID_OPTIONS" in ln and "thrust" in ln for ln in comp.stderr)


def test_gcs_abort_mid_descent_climbs_and_hands_back(tmp_path: Path) -> None:
    with world(tmp_path, "px4") as (ports, sitl, comp):
        land(ports, comp)
        assert wait_phase(comp, "DESCENT", 60.0)
        time.sleep(1.0)
        alt0 = sitl_alt(sitl)
        r = procs.run_gcs("abort", ports)
        assert r.returncode == 0, r.stdout + r.stderr
        assert comp.wait_line(lambda s: "statustext precland: handed back" in s, 40.0), "never handed back"
        t_end = time.monotonic() + 5.0
        while time.monotonic() < t_end and sitl_mode(sitl) != "AUTO.LOITER":
            time.sleep(0.2)
        assert sitl_mode(sitl) == "AUTO.LOITER"
        assert sitl_alt(sitl) >= alt0 - 0.3  # climbed or held, never landed
        assert not any(ln.startswith("TOUCHDOWN") for ln in sitl.stdout)


def test_pilot_mode_change_stops_commanding_within_one_period(tmp_path: Path) -> None:
    from companion.flight_record import read_tlog

    with world(tmp_path, "px4", sitl_stdin=True) as (ports, sitl, comp):
        land(ports, comp)
        assert wait_phase(comp, "DESCENT", 60.0)
        sitl.send_line("mode posctl")
        assert comp.wait_line(lambda s: "pilot has control" in s, 5.0)
        time.sleep(1.5)
        rec = sorted((tmp_path / "records").glob("landing-*"))[0]  # the first core: the one that flew
    msgs = read_tlog(rec / "flight.tlog")
    hb = [(t, m.custom_mode) for t, m in msgs if m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1 and m.get_srcComponent() == 1]
    t_offboard = next(t for t, mode in hb if mode == 393216)
    t_mode = next(t for t, mode in hb if t > t_offboard and mode != 393216)  # the heartbeat showing the pilot's mode
    after = [t for t, m in msgs if m.get_type() == "SET_ATTITUDE_TARGET" and t > t_mode]
    assert not after or max(after) - t_mode <= 0.02 + 0.005, [a - t_mode for a in after]
    assert len(after) <= 1


def test_daemon_killed_mid_descent_failsafe_no_hard_impact(tmp_path: Path) -> None:
    with world(tmp_path, "px4") as (ports, sitl, comp):
        land(ports, comp)
        assert wait_phase(comp, "DESCENT", 60.0)
        comp.kill(signal.SIGKILL)
        t_kill = time.monotonic()
        while time.monotonic() - t_kill < 3.0 and sitl_mode(sitl) == "OFFBOARD":
            time.sleep(0.1)
        assert sitl_mode(sitl) != "OFFBOARD", "no failsafe"
        assert time.monotonic() - t_kill < 2.5
        td = procs.touchdown_of(sitl, 8.0)
        if td is not None:  # the failsafe may land: then gently
            assert abs(td["vz_mps"]) < 1.0 and td["tilt_deg"] < 15.0, td
