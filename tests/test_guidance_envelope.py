"""The airframe envelope (guidance/envelope.py), the adapted v_m and the tilted drag feed-forward (3.3)."""

import dataclasses
import math

import numpy as np
import pytest

from guidance.envelope import (
    adapted_v_m,
    approach_cap_mps,
    envelope_of,
    max_airspeed_mps,
    max_ground_speed_mps,
    required_airspeed_mps,
    thrust_map_n,
)
from guidance.inversion import G_MPS2, drag_feedforward, tilted_drag_feedforward
from guidance.params import VehicleModel

PELICAN = VehicleModel()  # 1.6 kg, mu 0.10 / 0.10 / 0.15, 30 deg, 6 m/s^2, (4.1) up to 0.95


def test_max_airspeed_by_hand():
    # sqrt(1.6 * 9.80665 * sin 30 / 0.1) / cos 30 = sqrt(78.4532) / 0.866025 = 10.2276 m/s
    assert max_airspeed_mps(1.6, 0.1, math.radians(30)) == pytest.approx(10.2276, abs=1e-4)
    # 40 deg: sqrt(1.6 * 9.80665 * 0.642788 / 0.1) / 0.766044 = 10.0428 / 0.766044 = 13.110 m/s
    assert max_airspeed_mps(1.6, 0.1, math.radians(40)) == pytest.approx(13.110, abs=1e-3)
    # small angles: the thesis's level balance m g tan = mu v^2
    th = math.radians(2.0)
    assert max_airspeed_mps(1.6, 0.1, th) == pytest.approx(math.sqrt(1.6 * G_MPS2 * math.tan(th) / 0.1), rel=2e-3)


@pytest.mark.parametrize("tilt_deg", [10.0, 30.0, 40.0])
def test_max_airspeed_is_a_steady_state_of_the_body_axis_drag_model(tilt_deg):
    """Net force zero at (tilt, v_max) with drag per body axis on the body airspeed (sitl/vehicle.py)."""
    m, mu = 1.6, np.array([0.10, 0.10, 0.15])
    th = math.radians(tilt_deg)
    v = max_airspeed_mps(m, mu[0], th)
    # Flying +x through still air, pitched nose-down by th: body x = (cos, 0, -sin), body z = (sin, 0, cos).
    x_b, z_b = np.array([math.cos(th), 0, -math.sin(th)]), np.array([math.sin(th), 0, math.cos(th)])
    air = np.array([-v, 0.0, 0.0])  # air relative to the vehicle
    bx, bz = air @ x_b, air @ z_b
    drag = mu[0] * abs(bx) * bx * x_b + mu[2] * abs(bz) * bz * z_b
    thrust = m * G_MPS2 * math.cos(th) + mu[2] * (v * math.sin(th)) ** 2  # what the envelope says it costs
    net = drag + thrust * z_b + np.array([0, 0, -m * G_MPS2])
    assert np.allclose(net, 0.0, atol=1e-9)


def test_envelope_of_the_pelican_names_the_key_that_limits():
    env = envelope_of(PELICAN)
    assert env.limit_key == "vehicle.max_tilt_deg" and env.tilt_deg == pytest.approx(30.0)
    assert env.max_airspeed_mps == pytest.approx(10.2276, abs=1e-4)
    # (4.1) at 0.95: 23.133 * 0.9025 + 21.646 * 0.95 - 0.492 = 40.949 N
    assert env.thrust_max_n == pytest.approx(40.949, abs=1e-3) == thrust_map_n(PELICAN, 0.95)
    # level at the limit: 1.6 g cos 30 + 0.15 (10.2276 sin 30)^2 = 13.588 + 3.923 = 17.511 N
    assert env.thrust_at_limit_n == pytest.approx(17.511, abs=1e-3)
    assert env.describe() == "10.2 m/s at the 30 deg tilt limit (vehicle.max_tilt_deg)"
    # 40 deg with the 6 m/s^2 command clip: atan(6 / g) = 31.46 deg is what is flown
    e40 = envelope_of(dataclasses.replace(PELICAN, max_tilt_deg=40.0))
    assert e40.limit_key == "vehicle.max_accel_mps2" and e40.tilt_deg == pytest.approx(31.46, abs=0.01)
    e40 = envelope_of(dataclasses.replace(PELICAN, max_tilt_deg=40.0, max_accel_mps2=8.5))
    assert e40.limit_key == "vehicle.max_tilt_deg" and e40.max_airspeed_mps == pytest.approx(13.110, abs=1e-3)
    assert e40.thrust_at_limit_n < 0.6 * e40.thrust_max_n  # 22.7 of 40.9 N: the height loop keeps authority


def test_envelope_thrust_ceiling():
    # (4.1) at 0.6: 23.133 * 0.36 + 21.646 * 0.6 - 0.492 = 20.8235 N; no margin: acos(15.691 / 20.823) = 41.10 deg
    v = dataclasses.replace(PELICAN, thrust_max=0.6, max_tilt_deg=45.0, max_accel_mps2=30.0)
    env = envelope_of(v, up_margin_mps2=0.0)
    assert env.limit_key == "vehicle.thrust_max"
    assert env.tilt_deg == pytest.approx(math.degrees(math.acos(1.6 * G_MPS2 / 20.82348)), abs=1e-6)
    assert env.tilt_deg == pytest.approx(41.10, abs=0.01)
    assert envelope_of(v, up_margin_mps2=4.0).max_airspeed_mps == 0.0  # cannot even climb at 4 m/s^2


def test_ground_speed_in_a_wind_by_hand():
    w = np.array([3.0, 0.0])
    assert max_ground_speed_mps(10.0, np.array([1.0, 0.0]), w) == pytest.approx(13.0)  # downwind
    assert max_ground_speed_mps(10.0, np.array([-2.0, 0.0]), w) == pytest.approx(7.0)  # upwind
    assert max_ground_speed_mps(10.0, np.array([0.0, 5.0]), w) == pytest.approx(math.sqrt(91.0))  # crosswind
    assert max_ground_speed_mps(10.0, np.array([0.0, 1.0]), np.array([12.0, 0.0])) == 0.0  # cannot hold the track
    assert max_ground_speed_mps(10.0, np.array([0.0, 1.0]), None) == pytest.approx(10.0)
    assert required_airspeed_mps(np.array([1.0, 0.0]), np.array([-3.0, 3.0])) == pytest.approx(5.0)


def test_adapted_v_m():
    assert adapted_v_m(6.0, 3.0, 2.0, 9.0) == 6.0  # slow target: the thesis's v_m
    assert adapted_v_m(6.0, 4.5, 2.0, 9.0) == pytest.approx(6.5)  # within the margin: target + margin
    assert adapted_v_m(6.0, 8.0, 2.0, 9.2) == pytest.approx(9.2)  # capped by the airframe
    assert adapted_v_m(6.0, 10.0, 2.0, 4.0) == 6.0  # a headwind cap never slows below v_m
    assert adapted_v_m(6.0, float("nan"), 2.0, 9.0) == 6.0


def test_approach_cap_keeps_the_margin_unless_that_cannot_close_on_the_target():
    east = np.array([1.0, 0.0])
    # a 12 m/s airframe, 90 % = 10.8 m/s: a 9 m/s target is caught within the margin
    assert approach_cap_mps(12.0, 0.9, east, None, 9.0) == pytest.approx(10.8)
    # an 11 m/s target is inside the envelope (no feasibility abort) but faster than 90 %: spend it all
    assert approach_cap_mps(12.0, 0.9, east, None, 11.0) == pytest.approx(12.0)
    # a 4 m/s headwind along the track: 6.8 m/s at 90 %, 8 m/s with the whole envelope
    head = np.array([-4.0, 0.0])
    assert approach_cap_mps(12.0, 0.9, east, head, 5.0) == pytest.approx(6.8)
    assert approach_cap_mps(12.0, 0.9, east, head, 7.0) == pytest.approx(8.0)
    # beyond the whole envelope the cap stays below the target: feasibility's abort decides
    assert approach_cap_mps(12.0, 0.9, east, None, 13.0) == pytest.approx(12.0)
    assert approach_cap_mps(12.0, 0.9, east, None, float("nan")) == pytest.approx(10.8)


def test_tilted_feedforward_holds_the_airspeed_and_is_3_3_when_slow():
    mu = np.array([0.1, 0.1, 0.15])
    for v in (4.0, 10.5, 13.0):
        u = tilted_drag_feedforward(np.array([v, 0.0]), mu, 1.6)
        th = math.atan(u[0] / G_MPS2)  # the tilt the inversion (3.1)-(3.2) gives level
        assert 1.6 * G_MPS2 * math.sin(th) == pytest.approx(0.1 * (v * math.cos(th)) ** 2, rel=1e-9)
    # 10.5 m/s: (3.3) asks 6.89 m/s^2, the tilted balance 5.90 (tan 31.0 deg * g)
    assert drag_feedforward(np.array([10.5, 0.0]), mu, 1.6)[0] == pytest.approx(6.890, abs=1e-3)
    assert tilted_drag_feedforward(np.array([10.5, 0.0]), mu, 1.6)[0] == pytest.approx(5.90, abs=0.01)
    slow = np.array([1.0, -0.7])
    assert np.allclose(tilted_drag_feedforward(slow, mu, 1.6), drag_feedforward(slow, mu, 1.6), rtol=1e-4)
    assert np.all(tilted_drag_feedforward(np.zeros(2), mu, 1.6) == 0.0)
