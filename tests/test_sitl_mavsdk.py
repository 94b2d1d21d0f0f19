"""MAVSDK-Python 4.x (native, ``mavsdk.asyncio``) as a real, independent client of ``python -m sitl``.

It connects on the offboard-API link, streams attitude and position, arms, starts
offboard with attitude setpoints, the simulated vehicle follows them (climbs with
thrust above hover, tilts as commanded), ``offboard.stop()`` hands back, and when
the setpoints stop the failsafe takes over within 1.5 s (watched on the GCS link).
"""

from __future__ import annotations

import asyncio
import time

import pytest

from companion.mavlink_codec import mavlink as M
from sitl_process import MavClient, run_sitl

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(120)]

import mavsdk.asyncio  # noqa: E402,F401 - a declared dependency: missing must fail, not skip


async def _first(agen, timeout=5.0):
    async def get():
        async for x in agen:
            return x
    return await asyncio.wait_for(get(), timeout)


async def _wait(pred_agen, pred, timeout):
    async def get():
        async for x in pred_agen:
            if pred(x):
                return x
    return await asyncio.wait_for(get(), timeout)


def _hover_thrust() -> float:
    from sitl.scenario import load_scenario
    from sitl.world import World

    return World(load_scenario("hover"), 0).hover_thrust_norm


def test_mavsdk_connects_arms_flies_offboard_and_failsafe():
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.asyncio.plugins.offboard import OffboardAsync
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
    from mavsdk.plugins.offboard import Attitude
    from mavsdk.plugins.telemetry import FlightMode

    hover = _hover_thrust()

    async def scenario(sp):
        gcs = MavClient(sp.gcs_port)
        try:
            cfg = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
            async with Mavsdk(cfg) as mav:
                handle = await mav.add_any_connection(f"udpin://127.0.0.1:{sp.api_port}")
                system = await mav.first_autopilot(timeout_s=20.0)
                assert system is not None, "MAVSDK found no autopilot"
                tel, act, off = TelemetryAsync(system), ActionAsync(system), OffboardAsync(system)
                att = await _first(tel.subscribe_attitude_euler())
                assert abs(att.roll_deg) < 5 and abs(att.pitch_deg) < 5
                await _wait(tel.subscribe_health(), lambda h: h.is_global_position_ok and h.is_armable, 20.0)
                pos = await _first(tel.subscribe_position())
                assert abs(pos.relative_altitude_m) < 1.0  # hover scenario: on the ground
                await act.arm()
                await _wait(tel.subscribe_armed(), lambda a: a, 5.0)
                yaw = att.yaw_deg
                # climb with thrust above hover
                await off.set_attitude(Attitude(0.0, 0.0, yaw, min(1.0, hover + 0.15)))
                await off.start()
                assert await off.is_active()
                await _wait(tel.subscribe_flight_mode(), lambda m: m == FlightMode.OFFBOARD, 5.0)
                await asyncio.sleep(3.0)
                pos = await _first(tel.subscribe_position())
                assert pos.relative_altitude_m > 2.0
                # tilt as commanded: 10 deg roll at hover thrust
                await off.set_attitude(Attitude(10.0, 0.0, yaw, hover + 0.03))
                await asyncio.sleep(1.5)
                att = await _first(tel.subscribe_attitude_euler())
                assert att.roll_deg == pytest.approx(10.0, abs=2.5)
                assert abs(att.pitch_deg) < 3.0
                # offboard.stop() hands back (PX4: hold)
                await off.set_attitude(Attitude(0.0, 0.0, yaw, hover))
                await asyncio.sleep(0.5)
                await off.stop()
                await _wait(tel.subscribe_flight_mode(), lambda m: m == FlightMode.HOLD, 5.0)
                assert not await off.is_active()
                # again, then the setpoints stop (the client's link goes away): failsafe <= 1.5 s
                await off.set_attitude(Attitude(0.0, 0.0, yaw, hover))
                await off.start()
                await _wait(tel.subscribe_flight_mode(), lambda m: m == FlightMode.OFFBOARD, 5.0)
                gcs.wait_peer()
                gcs.heartbeat()
                ack = gcs.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_HEARTBEAT, 50000)
                assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
                hb = gcs.wait_for("HEARTBEAT", 2.0, lambda m: m.get_srcSystem() == 1)
                assert hb.custom_mode == 393216  # OFFBOARD
                await mav.remove_connection(handle)
                t_stop = time.monotonic()
                hb = await asyncio.get_running_loop().run_in_executor(None, lambda: gcs.wait_for(
                    "HEARTBEAT", 4.0, lambda m: m.get_srcSystem() == 1 and m.custom_mode != 393216))
                dt = time.monotonic() - t_stop
                assert hb is not None and hb.custom_mode == 50593792  # AUTO.LOITER
                assert dt < 1.5
        finally:
            gcs.close()

    with run_sitl("px4", "hover") as sp:
        asyncio.run(asyncio.wait_for(scenario(sp), 90))
        assert sp.alive()
