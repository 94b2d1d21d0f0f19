"""A heaving deck (the ship world: 1 m of heave at 8 s) in lockstep: the height filter's pad vertical
velocity w (estimation/height.py) reaches the autopilot in ArduPilot's thrust-as-climb-rate reading,
which holds the *vehicle's* climb rate: a descent of 0.4 m/s onto a deck rising at 0.5 m/s is 0.1 m/s
up for the vehicle.

Measured (synthetic vision, seeds 1-4, touchdown speed relative to the deck): with w fed 0.25 / 0.48
/ 0.63 / 0.27 m/s, without 0.83 / 0.28 / 0.87 / 0.79 m/s.  Seed 1 is flown both ways here."""

from __future__ import annotations

import pytest

import guidance.lander as lander_mod
from guidance.params import load_lander_config
from harness.fly import fly

pytestmark = pytest.mark.timeout(600)


def _ship_climb_rate_landing():
    return fly("ship", 1, flavour="ardupilot", ardupilot_thrust="climb_rate", vision="synthetic",
               lander_cfg=load_lander_config("lander_ship"))


def test_the_decks_climb_rate_is_added_to_ardupilots_climb_rate_intent(monkeypatch):
    with_w = _ship_climb_rate_landing()
    monkeypatch.setattr(lander_mod.Lander, "_pad_climb_rate", lambda self, t_s: 0.0)
    without = _ship_climb_rate_landing()
    assert with_w.success, with_w.reason
    assert abs(with_w.touchdown_vz_mps) < 0.6, with_w.touchdown_vz_mps
    assert abs(without.touchdown_vz_mps) > abs(with_w.touchdown_vz_mps) + 0.3, (without.touchdown_vz_mps,
                                                                               with_w.touchdown_vz_mps)
