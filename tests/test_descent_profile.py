"""The descent profile below low_height_m (guidance/descent_profile.py): a fast band, an exponential
flare to a touchdown rate, and the flare's acceleration fed forward to the height loop."""

from __future__ import annotations

import math

import numpy as np
import pytest

from guidance.descent_profile import DescentProfile
from guidance.height import HeightController
from guidance.lander import Lander
from estimation.measurements import Phase
from guidance.params import HeightParams, load_lander_config
from test_last_metre import GEAR_M, DeckWorld, _cfg

PROF = DescentProfile(band_rate_mps=0.8, touchdown_rate_mps=0.3, flare_gain_per_s=2.0, touchdown_height_m=0.1)


def test_the_profile_is_the_band_above_the_flare_the_touchdown_rate_below_it_and_continuous() -> None:
    assert PROF.flare_top_m() == pytest.approx(0.1 + 0.5 / 2.0) and PROF.flare_top_m(0.2) == pytest.approx(0.2 + 0.25)
    assert PROF.rate_mps(1.4) == 0.8 and PROF.rate_mps(PROF.flare_top_m() + 0.01) == 0.8
    assert PROF.rate_mps(0.1) == pytest.approx(0.3) and PROF.rate_mps(0.0) == 0.3  # never below v_td, never 0
    hs = np.linspace(-0.2, 1.5, 3401)
    v = np.array([PROF.rate_mps(float(h)) for h in hs])
    assert np.all(np.abs(np.diff(v)) <= 2.0 * (hs[1] - hs[0]) + 1e-12)  # Lipschitz k: no rate step anywhere
    assert not DescentProfile(0.0, 0.3, 2.0, 0.1).on and PROF.on


def test_the_feed_forward_is_the_flares_own_deceleration_at_the_speed_flown() -> None:
    # along a descent that follows the profile (dh/dt = -v(h)), d(-v)/dt by finite difference
    h, dt = 1.0, 1e-4
    checked = 0
    for _ in range(int(1.5 / dt)):
        v0 = PROF.rate_mps(h)
        h -= v0 * dt
        dv = -(PROF.rate_mps(h) - v0) / dt  # the upward acceleration of the commanded vertical velocity
        if PROF.touchdown_rate_mps + 1e-3 < PROF.rate_mps(h) < PROF.band_rate_mps - 1e-3:
            assert PROF.accel_ff_mps2(h, v0) == pytest.approx(dv, rel=1e-3)
            checked += 1
    assert checked > 1000
    assert PROF.accel_ff_mps2(1.0, 0.8) == 0.0 and PROF.accel_ff_mps2(0.05, 0.3) == 0.0  # constant-rate parts
    h = 0.2
    assert PROF.accel_ff_mps2(h, 0.0) == 0.0  # already stopped above the deck: nothing lifts it
    assert PROF.accel_ff_mps2(h, 5.0) == pytest.approx(2.0 * PROF.rate_mps(h))  # at most the profile's own
    # the rangefinder's minimum as the floor: the flare ends there, not at h_td below it
    assert PROF.rate_mps(0.2, floor_m=0.2) == pytest.approx(0.3) and PROF.accel_ff_mps2(0.15, 0.3, floor_m=0.2) == 0.0


def test_the_height_loop_adds_the_feed_forward_and_is_unchanged_without_it() -> None:
    hc = HeightController(HeightParams())
    a0 = hc.update(0.02, 1.0, 1.1, -0.4, -0.5, integrate=False)
    assert hc.update(0.02, 1.0, 1.1, -0.4, -0.5, integrate=False, accel_ff_mps2=0.0) == a0
    assert hc.update(0.02, 1.0, 1.1, -0.4, -0.5, integrate=False, accel_ff_mps2=1.0) == pytest.approx(a0 + 1.0)


def _land(**tracking) -> tuple[DeckWorld, Lander, float]:
    w = DeckWorld(seed=3, p=np.array([-3.0, 0.0, 4.0]), vt=np.array([1.0, 0.0, 0.0]), wind=np.array([1.0, 0.0, 0.0]))
    L = Lander(_cfg(descent_gate="contact", contact_error_m=0.10, go_around_error_m=0.3, touchdown_confirm="contact",
                    touchdown_height_m=GEAR_M, **tracking))
    w.fly_until_landed(L, t_end=150.0)
    t_final = next(tr[0] for tr in L.transitions if tr[2].value == "FINAL")
    return w, L, w.contact_t - t_final


def test_the_flare_meets_the_deck_at_the_touchdown_rate_and_the_blind_part_is_shorter() -> None:
    w0, _, blind0 = _land()  # the thesis rates: 0.4 m/s throughout
    wf, _, blindf = _land(low_descent_rate_mps=0.8, touchdown_rate_mps=0.3, flare_gain_per_s=2.0)
    wc, _, _ = _land(low_descent_rate_mps=0.8, touchdown_rate_mps=0.8)  # the band without a flare (control)
    for w in (w0, wf, wc):
        assert w.contact == "deck", (w.contact, w.contact_err_m)
    assert -wc.contact_vz_mps > 0.65, f"control: the fast band met the deck at {-wc.contact_vz_mps:.2f} m/s"
    assert -wf.contact_vz_mps < 0.45, f"the flare met the deck at {-wf.contact_vz_mps:.2f} m/s"
    assert blindf < 0.85 * blind0, (blindf, blind0)  # point-mass world: 1.24 s vs 1.63 s


def test_off_by_default_and_in_every_shipped_config() -> None:
    assert not DescentProfile.from_params(load_lander_config("lander").tracking).on
    assert not DescentProfile.from_params(load_lander_config("lander_tuned").tracking).on


def test_a_go_around_in_the_flare_still_climbs_and_lands_on_the_deck() -> None:
    """The flare's velocity mode puts the height command at the vehicle; a go-around (a target braking
    under the blind final) sets it 1 m above, and the next fix must not pull it back down."""
    from test_last_metre import _braking_deck_world, _tuned

    w = _braking_deck_world()
    L = Lander(_tuned(go_around_error_m=0.2, low_descent_rate_mps=0.8, touchdown_rate_mps=0.3, flare_gain_per_s=2.0))
    heights: list[tuple[float, float]] = []
    orig_step = L.step

    def step(t):
        sp = orig_step(t)
        heights.append((t, float(w.p[2] - w.pt[2])))
        return sp
    L.step = step
    w.fly_until_landed(L, t_end=150.0)
    ga = [tr for tr in L.transitions if tr[3].startswith("go-around: horizontal error")]
    assert ga, [tr[3] for tr in L.transitions]
    t_ga, h_ga = ga[0][0], next(h for t, h in heights if t >= ga[0][0])
    climbed = max(h for t, h in heights if t_ga <= t <= t_ga + 5.0) - h_ga
    assert climbed > 0.5, f"the go-around at {h_ga:.2f} m climbed only {climbed:.2f} m"
    assert L.phase == Phase.LANDED and w.contact == "deck" and w.contact_err_m < 0.2, (w.contact, w.contact_err_m)
