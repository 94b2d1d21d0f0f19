"""The last metre (issues 11 and 12): go around instead of landing off the deck; touchdown only on
contact evidence, never motors off on the predicted height alone; the rangefinder's contact branch.

Flown closed-loop in the point-mass world of the Lander's unit tests, given here a deck of finite
size with the ground below it, landing gear, and a rangefinder that clips at its minimum as real
sonars do (sitl's Rangefinder, 2.25), so a run can end on the deck, past its edge, or not at all.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy.spatial.transform import Rotation

from _lander_pointmass import G, PointMassWorld
from estimation.measurements import ImuSample, Phase, RangeSample, VehicleNavSample
from guidance.lander import Lander
from guidance.params import LanderConfig, load_lander_config

GEAR_M = 0.12  # CG above the feet, as sitl's Pelican


class DeckWorld(PointMassWorld):
    """PointMassWorld + a square deck (half-size ``deck_half_m`` around the pad) at the pad's height,
    the ground at z = 0, gear, contact that holds the vehicle on what it touched, and a rangefinder."""

    def __init__(self, *a, deck_half_m: float = 0.5, range_min_m: float = 0.2, vision_z_bias_m: float = 0.0,
                 on_final=None, impact_s: float = 0.0, **kw) -> None:
        super().__init__(*a, **kw)
        self.deck_half_m = deck_half_m
        self.range_min_m = range_min_m
        self.vision_z_bias_m = vision_z_bias_m
        self.on_final = on_final  # called once with the world when the Lander first enters FINAL
        self.contact: str | None = None  # "deck" / "ground" after the first contact
        self.contact_t: float | None = None
        self.contact_err_m = math.nan
        self.contact_vz_mps = math.nan
        self._final_seen = False
        self.target_brake_mps2 = 0.0  # the target decelerates at this to a stop (set by on_final)
        # > 0: the contact's deceleration reaches the accelerometer over this long (as sitl's world)
        self.impact_s = impact_s
        self.jolts: list[tuple[float, float, float]] = []  # (t0, t1, m/s^2 up): a gust's kick to the IMU
        self.jolt_below_m = 0.0  # > 0: one such kick (5 m/s^2, 0.2 s) once the CG is this close to the surface

    def _surface(self) -> tuple[float, bool]:
        d = self.p[:2] - self.pt[:2]
        on = abs(d[0]) <= self.deck_half_m and abs(d[1]) <= self.deck_half_m
        return (float(self.pt[2]) if on else 0.0), on

    def _capture(self, t: float) -> None:
        n = len(self._pending)
        super()._capture(t)
        if self.vision_z_bias_m and len(self._pending) > n:  # the pad seems closer (z up = +bias on P_r z)
            t_d, obs = self._pending[-1]
            z = obs.p_rel_q0_m.copy()
            z[2] += self.vision_z_bias_m
            self._pending[-1] = (t_d, dataclasses.replace(obs, p_rel_q0_m=z))

    def fly_until_landed(self, lander: Lander, t_end: float, dt: float = 0.002) -> None:
        k = 0
        started = False
        sp = None
        while self.t < t_end:
            t = self.t
            if k % 10 == 0:
                lander.on_attitude(_att(t, self.R()))
                lander.on_nav(VehicleNavSample(t, self.p + self.gps_bias, self.v.copy()))
            if k % 50 == 0:
                from estimation.measurements import TargetGpsSample
                lander.on_target_gps(TargetGpsSample(t, self.pt + self.tgt_bias, self.vt.copy()))
            if k % 4 == 0:
                if self.contact:  # at rest: the accelerometer feels the normal force only
                    f_b = np.array([0.0, 0.0, G])
                    if self.impact_s > 0 and t < self.contact_t + self.impact_s:  # ... and the impact
                        f_b[2] += -self.contact_vz_mps / self.impact_s
                else:
                    f = self.thrust * G / self.hover
                    va = self.wind - self.v
                    f_b = np.array([0, 0, f]) + self.R().inv().apply(np.sign(va) * self.mu * va * va / self.mass)
                    if self.jolt_below_m > 0 and self.p[2] - self._surface()[0] < self.jolt_below_m:
                        self.jolts.append((t, t + 0.2, 5.0))
                        self.jolt_below_m = 0.0
                    f_b[2] += sum(a for t0, t1, a in self.jolts if t0 <= t < t1)
                lander.on_imu(ImuSample(t, f_b, np.zeros(3)))
            if k % 25 == 0:
                surf, _ = self._surface()
                d = self.p[2] - surf
                lander.on_range(RangeSample(t, float(min(max(d, self.range_min_m), 7.0)), min_m=self.range_min_m))
            if k % 25 == 0 and self.camera_ok:
                self._capture(t)
            while self._pending and self._pending[0][0] <= t:
                lander.on_frame_detections(self._pending.pop(0)[1])
            if k % 20 == 0:
                if not started and t >= 0.5:
                    started, _ = lander.start(t)
                sp = lander.step(t)
                if lander.phase == Phase.FINAL and not self._final_seen:
                    self._final_seen = True
                    if self.on_final is not None:
                        self.on_final(self)
                if started and sp.phase in (Phase.LANDED, Phase.IDLE, Phase.ABORT) and self.contact:
                    return
                if started and sp.phase in (Phase.IDLE, Phase.ABORT):
                    return
            if self.contact:
                # on what it touched: carried by the deck (or resting on the ground) until motors off
                self.v = self.vt.copy() if self.contact == "deck" else np.zeros(3)
                self.p = self.p + self.v * dt
                self.pt = self.pt + self.vt * dt
                self.t += dt
                if lander.phase == Phase.LANDED:
                    return
            else:
                spd = float(np.hypot(*self.vt[:2]))
                if self.target_brake_mps2 > 0 and spd > 0:
                    self.vt[:2] *= max(0.0, spd - self.target_brake_mps2 * dt) / spd
                self._dynamics(sp, dt)
                surf, on_deck = self._surface()
                if self.p[2] - GEAR_M <= surf and self.t > 1.0:
                    self.contact = "deck" if on_deck else "ground"
                    self.contact_t = self.t
                    self.contact_err_m = float(np.hypot(*(self.p - self.pt)[:2]))
                    self.contact_vz_mps = float(self.v[2])
                    self.p[2] = surf + GEAR_M
                    self.roll = self.pitch = 0.0
            k += 1


def _att(t: float, R: Rotation):
    from estimation.measurements import AttitudeSample
    return AttitudeSample(t, R, np.zeros(3))


def _cfg(**tracking) -> LanderConfig:
    c = LanderConfig()
    return dataclasses.replace(c, tracking=dataclasses.replace(c.tracking, **tracking))


def _landed_reason(L: Lander) -> str:
    return next((tr[3] for tr in L.transitions if tr[2] == Phase.LANDED), "")


def _t_landed(L: Lander) -> float:
    return next(tr[0] for tr in L.transitions if tr[2] == Phase.LANDED)


def test_touchdown_is_not_declared_on_the_prediction_while_still_descending_above_the_deck() -> None:
    # Vision says the pad is 0.2 m closer than it is: the predicted height reaches touchdown_height_m
    # 0.2 m above the deck.  'predicted' (the thesis) cuts the motors there; 'contact' keeps descending
    # under thrust until the feet are on the deck and the vehicle has stopped.
    runs = {}
    for mode in ("predicted", "contact"):
        w = DeckWorld(seed=2, p=np.array([-2.0, 0.0, 4.0]), vt=np.array([0.5, 0.0, 0.0]), wind=np.array([1.0, 0.0, 0.0]),
                      vision_z_bias_m=0.2, range_min_m=0.3)
        # a 0.3 m sonar with rangefinder_contact_max_m 0.1: the sonar is no evidence, only the stall is
        cfg = _cfg(touchdown_confirm=mode, rangefinder_contact_max_m=0.1)
        L = Lander(cfg)
        w.fly_until_landed(L, t_end=90.0)
        runs[mode] = (w, L)
    w, L = runs["predicted"]
    assert L.phase == Phase.LANDED and _t_landed(L) < w.contact_t, \
        "the thesis rule should declare touchdown before contact here (else this test proves nothing)"
    assert w.contact_vz_mps < -1.0, w.contact_vz_mps  # ... and the vehicle falls the last 0.2 m
    w, L = runs["contact"]
    assert L.phase == Phase.LANDED, L.transitions[-3:]
    assert w.contact == "deck", (w.contact, w.contact_err_m)
    assert _t_landed(L) >= w.contact_t, (_t_landed(L), w.contact_t)  # never before the feet touched
    assert "stopped descending" in _landed_reason(L), _landed_reason(L)
    assert w.contact_vz_mps > -0.8, w.contact_vz_mps  # a powered descent onto the deck, not a fall


def test_the_rangefinder_branch_fires_with_a_sensor_that_reads_its_minimum_when_close() -> None:
    # A 0.2 m sonar never reads the 0.12 m of a CG over landed feet; at its minimum (three readings in a
    # row, the prediction near the deck) it is contact evidence.  The default rule (a reading below
    # touchdown_height_m + 0.05 = 0.13 m) could never fire with it.
    w = DeckWorld(seed=3, p=np.array([-2.0, 0.0, 4.0]), vt=np.array([0.3, 0.0, 0.0]), wind=np.array([1.0, 0.0, 0.0]),
                  range_min_m=0.2)
    L = Lander(_cfg(touchdown_confirm="contact"))
    heights = []
    orig = L.on_range

    def on_range(s):
        heights.append((s.t_s, float(w.p[2] - GEAR_M - w._surface()[0])))
        orig(s)

    L.on_range = on_range
    w.fly_until_landed(L, t_end=90.0)
    assert L.phase == Phase.LANDED, L.transitions[-3:]
    why = _landed_reason(L)
    assert "rangefinder at its minimum 0.20 m and stopped descending" in why, why
    assert _t_landed(L) >= w.contact_t, (_t_landed(L), w.contact_t)  # never with the feet in the air
    assert _t_landed(L) - w.contact_t < 0.35, (_t_landed(L), w.contact_t)  # quicker than the bare stall (0.5 s)
    assert w.contact_vz_mps > -0.6, w.contact_vz_mps  # a powered contact, not a drop


def test_a_sonar_at_its_minimum_with_the_feet_still_up_is_not_a_touchdown() -> None:
    """A light airframe: the CG sits 0.06 m over its feet, far below the 0.2 m sonar's minimum, so the sonar
    reads its minimum with the feet ~0.14 m up.  Motors must stay on until the vehicle has stopped on the deck."""
    global GEAR_M
    old = GEAR_M
    GEAR_M = 0.06
    try:
        w = DeckWorld(seed=3, p=np.array([-2.0, 0.0, 4.0]), vt=np.array([0.3, 0.0, 0.0]), wind=np.array([1.0, 0.0, 0.0]),
                      range_min_m=0.2)
        L = Lander(_tuned(touchdown_height_m=0.06))  # touchdown_height_m = its gear height, as documented
        w.fly_until_landed(L, t_end=90.0)
    finally:
        GEAR_M = old
    assert L.phase == Phase.LANDED and w.contact == "deck", (L.transitions[-3:], w.contact)
    assert _t_landed(L) >= w.contact_t, (_t_landed(L), w.contact_t)
    assert w.contact_vz_mps > -0.6, w.contact_vz_mps


def test_a_single_false_short_reading_at_the_minimum_is_not_a_touchdown() -> None:
    L = Lander(_cfg(touchdown_confirm="contact"))
    L.on_range(RangeSample(1.0, 0.2, min_m=0.2))
    L.on_range(RangeSample(1.05, 1.5, min_m=0.2))
    L.on_range(RangeSample(1.10, 0.2, min_m=0.2))
    assert L._range_low_n == 1  # not three in a row
    for i in range(2):
        L.on_range(RangeSample(1.2 + 0.05 * i, 0.2, min_m=0.2))
    assert L._range_low_n == 3  # three in a row now
    L.on_range(RangeSample(1.35, None, min_m=0.2))  # no echo breaks the run
    assert L._range_low_n == 0


def _tuned(**tracking) -> LanderConfig:
    """Thesis gains with lander_tuned's last-metre rules (the contact gate, a go-around at 0.2 m)."""
    kw = dict(descent_gate="contact", contact_error_m=0.10, go_around_error_m=0.2, touchdown_confirm="contact")
    kw.update(tracking)
    return _cfg(**kw)


def _target_brakes_to_a_stop_when_final_starts(w: DeckWorld) -> None:
    # the car under the vehicle brakes hard (3 m/s^2) to a stop just as the blind descent begins
    w.target_brake_mps2 = 3.0


def _braking_deck_world(on_final=_target_brakes_to_a_stop_when_final_starts) -> DeckWorld:
    """A car at 2 m/s with a small deck (0.7 m square) that does ``on_final`` as the blind final starts."""
    return DeckWorld(seed=4, p=np.array([-3.0, 0.0, 4.0]), vt=np.array([2.0, 0.0, 0.0]), wind=np.array([1.0, 0.0, 0.0]),
                     deck_half_m=0.35, on_final=on_final)


def test_a_target_that_stops_under_the_blind_final_makes_the_vehicle_go_around_not_land_off_the_deck() -> None:
    outcomes = {}
    for ga in (0.0, 0.2):
        w = _braking_deck_world()
        L = Lander(_tuned(go_around_error_m=ga, touchdown_confirm="contact" if ga else "predicted"))
        w.fly_until_landed(L, t_end=150.0)
        outcomes[ga] = (w, L)
    w, L = outcomes[0.0]
    assert w.contact == "ground" or w.contact_err_m > 0.2, \
        f"without the go-around this stop should put it off the deck ({w.contact}, {w.contact_err_m:.2f} m)"
    w, L = outcomes[0.2]
    reasons = [tr[3] for tr in L.transitions]
    assert any(r.startswith("go-around: horizontal error") for r in reasons), reasons
    assert L.phase == Phase.LANDED and w.contact == "deck", (w.contact, w.contact_err_m, reasons[-3:])
    assert w.contact_err_m < 0.2, w.contact_err_m
    assert _t_landed(L) >= w.contact_t  # after the go-arounds too: motors off only once on the deck


def test_after_a_go_around_nothing_descends_again_before_a_fresh_fix() -> None:
    # The camera goes dark for 4 s at the first go-around: the vehicle must climb and hold (no descent,
    # no FINAL) on the prediction that just drifted, and descend again only once it sees the pad.
    w = _braking_deck_world()
    L = Lander(_tuned(descent_fix_max_age_s=0.0))  # the go-around's own rule, not the stale-fix one
    dark: list[float] = []
    orig_cap = w._capture
    w._capture = lambda t: None if dark and dark[0] <= t < dark[0] + 4.0 else orig_cap(t)
    h_cmd: list[tuple[float, str, float]] = []
    orig_step = L.step

    def step(t):
        sp = orig_step(t)
        if not dark and any(tr[3].startswith("go-around") for tr in L.transitions):
            dark.append(t)
        h_cmd.append((t, L.phase.value, float(L._h_cmd)))
        return sp

    L.step = step
    w.fly_until_landed(L, t_end=150.0)
    assert dark, "no go-around happened (the test needs one)"
    t0 = dark[0]
    in_dark = [x for x in h_cmd if t0 + 0.1 < x[0] < t0 + 4.0]
    assert in_dark and all(x[1] == "DESCENT" for x in in_dark), {x[1] for x in in_dark}
    assert max(x[2] for x in in_dark) - in_dark[-1][2] < 1e-6, "the height command came down in the dark"


def test_lander_tuned_flies_the_last_metre_rules_and_the_legacy_config_the_old_ones() -> None:
    tuned, legacy = load_lander_config("lander_tuned"), load_lander_config("lander_tuned_legacy")
    assert tuned.tracking.touchdown_confirm == "contact" and tuned.tracking.go_around_error_m > 0
    assert legacy.tracking.touchdown_confirm == "predicted" and legacy.tracking.go_around_error_m == 0
    assert tuned.tracking.deck_edge_m > 0 and legacy.tracking.deck_edge_m == 0
    thesis = LanderConfig()
    assert thesis.tracking.touchdown_confirm == "predicted" and thesis.tracking.go_around_error_m == 0


def test_a_go_around_threshold_inside_the_blind_entry_error_is_refused_with_the_reason() -> None:
    import pytest

    from config.loader import ConfigError, from_dict
    from guidance.params import TrackingParams

    with pytest.raises(ConfigError, match="go_around_error_m 0.1 m must exceed the error the blind final may start with"):
        from_dict(TrackingParams, {"go_around_error_m": 0.1, "descent_gate": "contact", "contact_error_m": 0.1},
                  source="t.yaml", prefix="tracking")
    from_dict(TrackingParams, {"go_around_error_m": 0.2, "descent_gate": "contact", "contact_error_m": 0.1})


def test_a_go_around_with_the_error_gate_is_refused() -> None:
    import pytest

    from config.loader import ConfigError, from_dict
    from guidance.params import TrackingParams

    with pytest.raises(ConfigError, match="go_around_error_m needs descent_gate 'contact'"):
        from_dict(TrackingParams, {"go_around_error_m": 0.5, "descent_gate": "error"}, source="t.yaml", prefix="tracking")


def _fly_with_land_detector(ap_says_on_ground_after_s: float | None, *, stale_on_ground_at_start: bool = False):
    """A sonar that cannot tell contact (0.3 m minimum, not accepted as evidence) and a long stall rule
    (3 s), so only the autopilot's land detector (EXTENDED_SYS_STATE) can end the landing quickly: it
    reports ON_GROUND ``ap_says_on_ground_after_s`` after the feet touch (None = never)."""
    from estimation.measurements import LANDED_IN_AIR, LANDED_ON_GROUND, LandedStateSample

    w = DeckWorld(seed=3, p=np.array([-2.0, 0.0, 4.0]), vt=np.array([0.3, 0.0, 0.0]), wind=np.array([1.0, 0.0, 0.0]),
                  range_min_m=0.3)
    L = Lander(_tuned(rangefinder_contact_max_m=0.1, touchdown_stall_s=3.0))
    step = L.step

    def step_with_land_detector(t):
        if stale_on_ground_at_start:
            L.on_landed_state(LandedStateSample(t, LANDED_ON_GROUND))  # stuck from before a hand launch
        elif (ap_says_on_ground_after_s is not None and w.contact_t is not None
              and t >= w.contact_t + ap_says_on_ground_after_s):
            L.on_landed_state(LandedStateSample(t, LANDED_ON_GROUND))
        else:
            L.on_landed_state(LandedStateSample(t, LANDED_IN_AIR))
        return step(t)

    L.step = step_with_land_detector
    w.fly_until_landed(L, t_end=90.0)
    return w, L


def test_the_autopilots_land_detector_is_touchdown_evidence() -> None:
    w, L = _fly_with_land_detector(0.2)
    assert L.phase == Phase.LANDED and w.contact == "deck", L.transitions[-3:]
    assert "autopilot reports landed (EXTENDED_SYS_STATE ON_GROUND)" in _landed_reason(L), _landed_reason(L)
    assert 0.2 <= _t_landed(L) - w.contact_t < 0.3  # as soon as it says so, not the 3 s stall


def test_without_the_land_detector_the_stall_rule_still_lands() -> None:
    w, L = _fly_with_land_detector(None, stale_on_ground_at_start=True)
    assert L.phase == Phase.LANDED and w.contact == "deck", L.transitions[-3:]
    assert "stopped descending" in _landed_reason(L), _landed_reason(L)  # ON_GROUND stuck since before FINAL never counts
    assert _t_landed(L) - w.contact_t >= 3.0


def test_a_sonar_at_its_minimum_blocks_the_go_around_for_the_rest_of_final() -> None:
    """On the deck, before the stall is confirmed, the prediction keeps descending below the deck; no
    go-around may lift the vehicle off once the sonar has read its minimum in this FINAL (a surface is
    right under the feet).  A real-time landing climbed 1.6 m off the deck here."""
    import types

    L = Lander(_tuned())
    tr = L.cfg.tracking
    rel = types.SimpleNamespace(pos_sigma_m=np.array([0.01, 0.01, 0.01]))
    h_below = tr.touchdown_height_m - tr.touchdown_miss_m - 0.05
    assert "no contact" in L._go_around_reason(10.0, rel, np.zeros(3), 0.0, h_below)  # nothing under it
    for i in range(3):
        L.on_range(RangeSample(9.85 + 0.05 * i, 0.2, min_m=0.2))
    assert L._go_around_reason(10.0, rel, np.zeros(3), 0.0, h_below) == ""
    L.on_range(RangeSample(10.05, None, min_m=0.2))  # a dropped ping on the deck
    assert L._go_around_reason(10.5, rel, np.zeros(3), 0.5, h_below) == ""  # latched for this FINAL, any rule


def test_the_surface_latch_clears_once_the_rangefinder_says_the_vehicle_left_the_surface() -> None:
    """The latch that stops the go-around (and makes FINAL's timeout a touchdown) must not outlive the
    surface: after a go-around at the deck's edge a lockstep landing went FINAL on the sonar's minimum,
    climbed to 1.1 m, drifted 17 m blind with the go-around off and was 'touched down' by the timeout on
    the ground.  Readings clearly above the minimum for 0.5 s clear it; a bounce or a dropped ping not."""
    import types

    L = Lander(_tuned())
    rel = types.SimpleNamespace(pos_sigma_m=np.array([0.01, 0.01, 0.01]))
    far = 1.0  # an estimated error far beyond go_around_error_m: the rule fires whenever it may
    for i in range(3):
        L.on_range(RangeSample(10.0 + 0.05 * i, 0.2, min_m=0.2))
    assert L._go_around_reason(10.1, rel, np.zeros(3), far, 0.3) == ""  # latched: a surface under the feet
    t = 10.1
    for d in (0.3, 0.3, 0.3, 0.3, 0.3, 0.3, 0.3, 0.3, 0.3, 0.3, 0.3, 0.3):  # 0.6 s, 10 cm up: a bounce, still there
        t += 0.05
        L.on_range(RangeSample(t, d, min_m=0.2))
    assert L._go_around_reason(t, rel, np.zeros(3), far, 0.3) == ""
    for _ in range(6):  # 0.3 s clearly above the minimum, then a dropped ping: not yet
        t += 0.05
        L.on_range(RangeSample(t, 0.8, min_m=0.2))
    L.on_range(RangeSample(t + 0.05, None, min_m=0.2))
    assert L._go_around_reason(t + 0.05, rel, np.zeros(3), far, 0.7) == ""
    t += 0.05
    for _ in range(5):  # the climb goes on: 0.55 s above it in all
        t += 0.05
        L.on_range(RangeSample(t, 0.9, min_m=0.2))
    assert L._go_around_reason(t, rel, np.zeros(3), far, 0.8).startswith("horizontal error"), "still latched in the air"
    assert not L._final_range_min


def test_final_that_times_out_on_a_surface_lands_instead_of_climbing_off_it() -> None:
    """A stall that is never confirmed (here: a 20 s stall rule, the sonar's shortcut off) used to end
    FINAL after final_timeout_s with a 5 m climb to re-acquire -- a take-off from the deck the vehicle
    sat on (sitl's ship row: a heaving deck never looks stalled).  With the rangefinder at its minimum
    in that FINAL, the timeout is the touchdown."""
    w = DeckWorld(seed=3, p=np.array([-2.0, 0.0, 4.0]), vt=np.array([0.3, 0.0, 0.0]), wind=np.array([1.0, 0.0, 0.0]))
    L = Lander(_tuned(rangefinder_contact_max_m=0.1, touchdown_stall_s=5.0, final_timeout_s=3.0))
    w.fly_until_landed(L, t_end=90.0)
    assert w.contact == "deck", L.transitions[-3:]
    assert L.phase == Phase.LANDED, L.transitions[-3:]
    assert "rangefinder at its minimum, no stall confirmed" in _landed_reason(L), _landed_reason(L)
    assert not any(tr[1] == Phase.FINAL and tr[2] != Phase.LANDED for tr in L.transitions), L.transitions


def test_the_pad_lost_at_the_deck_in_descent_is_a_final_descent_not_a_climb_off_it() -> None:
    """Vision says the pad is 1.5 m further than it is, so the vehicle meets the deck still in DESCENT
    (estimated height ~1.6 m, above the blind height); the camera then loses the pad.  With the sonar at
    its minimum that is not "pad lost low: climb 5 m to re-acquire" (a take-off from the deck,
    campaign_strong_wind seed 3) but FINAL, which ends landed on the deck."""
    w = DeckWorld(seed=3, p=np.array([-2.0, 0.0, 4.0]), vt=np.array([0.3, 0.0, 0.0]), wind=np.array([1.0, 0.0, 0.0]),
                  vision_z_bias_m=-1.5)
    L = Lander(_tuned(final_timeout_s=3.0))
    step = L.step

    def step_blind_on_the_deck(t):
        if w.contact:
            w.camera_ok = False  # the camera at the deck sees no whole tag
        return step(t)

    L.step = step_blind_on_the_deck
    w.fly_until_landed(L, t_end=90.0)
    assert w.contact == "deck"
    to_final = [tr for tr in L.transitions if tr[1] == Phase.DESCENT and tr[2] == Phase.FINAL]
    assert to_final and "with the rangefinder at its minimum" in to_final[-1][3], to_final
    assert -0.3 <= to_final[-1][0] - w.contact_t < 2.5, (to_final, w.contact_t)
    after = [tr for tr in L.transitions if tr[0] >= w.contact_t]
    assert not any(tr[2] == Phase.ACQUISITION for tr in after), after
    assert L.phase == Phase.LANDED, after


def test_on_the_deck_in_descent_with_the_pad_still_in_view_it_goes_final_not_back_up() -> None:
    """A height estimate 1.5 m too high (above the blind height at the deck), the camera still seeing the pad on the deck: DESCENT's height
    loop, commanding a height the estimate says is below, would lift the vehicle off the deck
    (mismatch_drag_double seed 1 rose 0.3 m, 1 s after contact).  The sonar at its minimum in
    DESCENT (three readings in a row) is FINAL at once."""
    w = DeckWorld(seed=3, p=np.array([-2.0, 0.0, 4.0]), vt=np.array([0.3, 0.0, 0.0]), wind=np.array([1.0, 0.0, 0.0]),
                  vision_z_bias_m=-1.5)
    L = Lander(_tuned(final_timeout_s=3.0))
    w.fly_until_landed(L, t_end=90.0)
    assert w.contact == "deck"
    to_final = [tr for tr in L.transitions if tr[1] == Phase.DESCENT and tr[2] == Phase.FINAL]
    assert to_final and "in DESCENT at" in to_final[-1][3] and "rangefinder at its minimum" in to_final[-1][3], to_final
    # the sonar reads its minimum from ~8 cm above the feet: the rule fires about at contact, within 1 s
    assert -0.3 <= to_final[-1][0] - w.contact_t < 1.0, (to_final, w.contact_t)
    after = [tr for tr in L.transitions if tr[0] >= w.contact_t]
    assert L.phase == Phase.LANDED and not any(tr[2] == Phase.ACQUISITION for tr in after), after


def test_an_impact_on_the_deck_in_descent_goes_final_at_once_and_lands():
    """As above, with the contact's deceleration in the accelerometer (as sitl's): DESCENT need not
    wait the 0.3 s at the sonar's minimum -- its frozen ramp had lifted mismatch_drag_double seed 1
    off the deck 0.02 s after contact -- the impact is FINAL at once, and LANDED right after."""
    w = DeckWorld(seed=3, p=np.array([-2.0, 0.0, 4.0]), vt=np.array([0.3, 0.0, 0.0]), wind=np.array([1.0, 0.0, 0.0]),
                  vision_z_bias_m=-1.5, impact_s=0.04, range_min_m=0.15)  # at its minimum 3 cm above: no 0.3 s before contact
    L = Lander(_tuned(final_timeout_s=3.0, impact_dv_mps=load_lander_config("lander_tuned").tracking.impact_dv_mps))
    w.fly_until_landed(L, t_end=90.0)
    assert w.contact == "deck"
    to_final = [tr for tr in L.transitions if tr[1] == Phase.DESCENT and tr[2] == Phase.FINAL]
    assert to_final and "an impact" in to_final[-1][3] and "in DESCENT at" in to_final[-1][3], to_final
    assert 0.0 <= to_final[-1][0] - w.contact_t < 0.1, (to_final, w.contact_t)
    assert L.phase == Phase.LANDED and _t_landed(L) - w.contact_t < 0.15, (L.transitions[-2:], w.contact_t)


def _target_brakes_and_camera_narrows_when_final_starts(w: DeckWorld) -> None:
    # the car brakes (3 m/s^2) as the blind descent begins, and the camera's view is narrow, so the pad
    # leaves it within a few centimetres of drift: the estimate, without fixes, never sees the stop
    w.target_brake_mps2 = 3.0
    w.fov_half_deg = 8.0


def test_the_pad_leaving_the_view_above_the_view_floor_in_final_is_a_go_around_not_a_blind_landing() -> None:
    # The error rule (go_around_error_m) is set out of reach: only the view rule can save the landing.
    outcomes = {}
    for floor in (0.0, 0.45):
        w = _braking_deck_world(_target_brakes_and_camera_narrows_when_final_starts)
        L = Lander(_tuned(go_around_error_m=3.0, final_view_floor_m=floor, descent_fix_max_age_s=0.3))
        w.fly_until_landed(L, t_end=150.0)
        outcomes[floor] = (w, L)
    w, L = outcomes[0.0]
    assert w.contact == "ground" or w.contact_err_m > 0.3, \
        f"without the view floor this stop should put it off the deck ({w.contact}, {w.contact_err_m:.2f} m)"
    w, L = outcomes[0.45]
    reasons = [tr[3] for tr in L.transitions]
    assert any(r.startswith("go-around: pad out of view") for r in reasons), reasons
    assert w.contact != "ground", (w.contact, w.contact_err_m, reasons[-3:])
    if w.contact == "deck":
        assert w.contact_err_m < 0.35 and L.phase == Phase.LANDED, (w.contact_err_m, reasons[-3:])


def test_a_centred_final_that_sees_the_pad_down_to_the_floor_lands_without_a_go_around() -> None:
    # The view rule must not fire when the pad stays in view down to the floor (the point-mass camera
    # loses it only 0.3 m above the pad, below the 0.45 m floor): one descent, no go-around.
    w = DeckWorld(seed=3, p=np.array([-3.0, 0.0, 4.0]), vt=np.array([1.0, 0.0, 0.0]), wind=np.array([1.0, 0.0, 0.0]))
    L = Lander(_tuned(final_view_floor_m=0.45, descent_fix_max_age_s=0.3))
    w.fly_until_landed(L, t_end=150.0)
    reasons = [tr[3] for tr in L.transitions]
    assert L.phase == Phase.LANDED and w.contact == "deck", reasons[-3:]
    assert not any("go-around" in r for r in reasons), reasons


def test_a_view_floor_at_or_above_the_blind_height_is_refused_with_the_reason() -> None:
    import pytest

    with pytest.raises(ValueError, match="final_view_floor_m 0.8 m must be below blind_height_m 0.8"):
        _tuned(final_view_floor_m=0.8, blind_height_m=0.8)


def test_the_rangefinder_seeing_the_ground_past_the_decks_edge_is_a_go_around() -> None:
    """tracking.deck_edge_m: the car brakes under the blind final and the vehicle drifts past the edge
    of its raised deck (0.3 m); the error rule is set out of reach, so only the sonar's evidence -- the
    surface now 0.3 m below the pad -- can stop the descent onto the ground."""
    outcomes = {}
    for edge in (0.0, 0.15):
        w = _braking_deck_world()
        L = Lander(_tuned(go_around_error_m=3.0, deck_edge_m=edge))
        w.fly_until_landed(L, t_end=150.0)
        outcomes[edge] = (w, L)
    w, L = outcomes[0.0]
    assert w.contact == "ground", f"control: without the rule the vehicle should land beside the deck ({w.contact}, {w.contact_err_m:.2f} m)"
    w, L = outcomes[0.15]
    reasons = [tr[3] for tr in L.transitions]
    assert any(r.startswith("go-around: rangefinder puts the surface 0.") and "past the deck's edge" in r for r in reasons), reasons
    assert w.contact != "ground", (w.contact, w.contact_err_m, reasons[-3:])


def test_a_centred_landing_on_a_raised_deck_never_sees_an_edge() -> None:
    # over the deck the sonar reads the pad's own surface: no go-around, one final, on the deck
    w = DeckWorld(seed=3, p=np.array([-3.0, 0.0, 4.0]), vt=np.array([1.0, 0.0, 0.0]), wind=np.array([1.0, 0.0, 0.0]))
    L = Lander(_tuned(deck_edge_m=0.15))
    w.fly_until_landed(L, t_end=150.0)
    reasons = [tr[3] for tr in L.transitions]
    assert L.phase == Phase.LANDED and w.contact == "deck", reasons[-3:]
    assert not any("go-around" in r for r in reasons), reasons


def test_the_deck_edge_clears_the_surface_latch_a_brush_of_the_edge_set() -> None:
    """zigzag_hard seed 2: the sonar read its minimum over the deck's edge (latched: no go-around), then
    the ground 0.3 m below the pad; the vehicle landed beside the deck.  The edge evidence wins over the
    latch (not over a stall in progress: a vehicle sitting on the deck is never lifted off it)."""
    import types

    L = Lander(_tuned(deck_edge_m=0.15))
    z_pad_m = [0.2]  # the height filter's CG height above the pad, as the test sets it
    L.height = types.SimpleNamespace(initialised=True, on_range=lambda s, R=None: None,
                                     predict=lambda t: types.SimpleNamespace(z_m=z_pad_m[0]),
                                     state=types.SimpleNamespace(b_sonar_m=0.0))
    rel = types.SimpleNamespace(pos_sigma_m=np.array([0.01, 0.01, 0.01]))
    t = 10.0
    for k in range(101):  # level, 100 Hz: the tilt correction needs the attitude at each reading
        L.on_attitude(_att(t + 0.01 * k, Rotation.identity()))
    for ph in (Phase.RENDEZVOUS, Phase.ACQUISITION, Phase.TRACKING, Phase.DESCENT, Phase.FINAL):
        L._sm.go(t, ph, "test")
    L._start_final_surface_reference()
    for _ in range(3):  # the deck's edge right under the sonar: its minimum, three times
        t += 0.05
        L.on_range(RangeSample(t, 0.2, min_m=0.2))
    assert L._go_around_reason(t, rel, np.zeros(3), 0.05, 0.2) == "" and L._final_range_min
    z_pad_m[0] = 0.15
    t += 0.05
    L.on_range(RangeSample(t, 0.45, min_m=0.2))  # one long echo: not an edge yet
    assert L._go_around_reason(t, rel, np.zeros(3), 0.05, 0.15) == ""
    for _ in range(3):  # the ground, 0.3 m below the pad, for 0.15 s
        t += 0.05
        L.on_range(RangeSample(t, 0.45, min_m=0.2))
    why = L._go_around_reason(t, rel, np.zeros(3), 0.05, 0.15)
    assert why.startswith("rangefinder puts the surface 0.30 m below the pad") and "edge" in why, why
    L._touch_s = t  # a stall in progress: the edge never lifts a vehicle that sits still
    assert L._go_around_reason(t + 0.01, rel, np.zeros(3), 0.05, 0.15) == ""


def test_one_long_echo_then_silence_is_not_an_edge_nor_off_the_surface() -> None:
    """A real sonar on the deck reads None below its minimum (companion/telemetry.py): one multipath
    echo followed by dropped pings must neither fire the deck-edge go-around nor clear the surface
    latch -- either would lift a vehicle off the deck it sits on."""
    import types

    L = Lander(_tuned(deck_edge_m=0.15))
    L.height = types.SimpleNamespace(initialised=True, on_range=lambda s, R=None: None,
                                     predict=lambda t: types.SimpleNamespace(z_m=0.12),
                                     state=types.SimpleNamespace(b_sonar_m=0.0))
    rel = types.SimpleNamespace(pos_sigma_m=np.array([0.01, 0.01, 0.01]))
    t = 10.0
    for k in range(201):
        L.on_attitude(_att(t + 0.01 * k, Rotation.identity()))
    for ph in (Phase.RENDEZVOUS, Phase.ACQUISITION, Phase.TRACKING, Phase.DESCENT, Phase.FINAL):
        L._sm.go(t, ph, "test")
    L._start_final_surface_reference()
    for _ in range(3):
        t += 0.05
        L.on_range(RangeSample(t, 0.2, min_m=0.2))
    assert L._go_around_reason(t, rel, np.zeros(3), 0.5, 0.12) == "" and L._final_range_min
    t += 0.05
    L.on_range(RangeSample(t, 0.9, min_m=0.2))  # one long echo (multipath)
    for _ in range(12):  # then 0.6 s of dropped pings
        t += 0.05
        L.on_range(RangeSample(t, None, min_m=0.2))
        assert L._go_around_reason(t, rel, np.zeros(3), 0.5, 0.12) == "", t
    assert L._final_range_min, "the latch was cleared by one echo"


def _impact_run(**world_kw) -> tuple[DeckWorld, Lander]:
    w = DeckWorld(seed=3, p=np.array([-2.0, 0.0, 4.0]), vt=np.array([0.3, 0.0, 0.0]), **world_kw)
    L = Lander(_tuned(impact_dv_mps=load_lander_config("lander_tuned").tracking.impact_dv_mps))
    w.fly_until_landed(L, t_end=90.0)
    return w, L


def test_the_decks_impact_in_the_accelerometer_is_touchdown_before_any_stall():
    """guidance/impact.py: a vehicle the deck levels in a strong wind lifts off within 0.04 s, never
    still long enough for the stall rule; the impact (here 40 ms of deceleration, as sitl's) is
    evidence at once, and the motors go off on the deck."""
    assert load_lander_config("lander_tuned").tracking.impact_dv_mps > 0  # lander_tuned flies it
    w, L = _impact_run(impact_s=0.04)
    assert w.contact == "deck", w.contact
    why = _landed_reason(L)
    assert why.startswith("touched down (impact:") and "rangefinder at its minimum" in why, L.transitions[-3:]
    assert _t_landed(L) - w.contact_t < 0.1, (_t_landed(L), w.contact_t)  # the stall needs > 0.1 s
    w0, L0 = _impact_run(impact_s=0.0)  # no impact felt: the stall rule, later
    assert w0.contact == "deck" and "impact" not in _landed_reason(L0) and _t_landed(L0) - w0.contact_t > 0.1


def test_no_impact_evidence_when_the_autopilot_does_not_fly_the_landers_thrust():
    """ArduPilot reading thrust as a climb rate makes its own thrust: the Lander's thrust number is
    then no base to judge the accelerometer by, so the impact is off (the stall rule lands it)."""
    w = DeckWorld(seed=3, p=np.array([-2.0, 0.0, 4.0]), vt=np.array([0.3, 0.0, 0.0]), impact_s=0.04)
    L = Lander(_tuned(impact_dv_mps=load_lander_config("lander_tuned").tracking.impact_dv_mps))
    L.set_thrust_flown(False)
    w.fly_until_landed(L, t_end=90.0)
    assert w.contact == "deck" and L.phase == Phase.LANDED
    assert "impact" not in _landed_reason(L), _landed_reason(L)


def test_a_jolt_in_the_accelerometer_above_the_sonars_minimum_is_not_a_touchdown():
    """A gust's upward kick of 5 m/s^2 for 0.2 s (1 m/s the thrust does not explain) in FINAL with the
    feet 30 cm above the deck, the sonar not at its minimum yet: no landing there (the motors would be
    cut 30 cm up)."""
    w = DeckWorld(seed=3, p=np.array([-2.0, 0.0, 4.0]), vt=np.array([0.3, 0.0, 0.0]), impact_s=0.04)
    w.jolt_below_m = GEAR_M + 0.30
    L = Lander(_tuned(impact_dv_mps=load_lander_config("lander_tuned").tracking.impact_dv_mps))
    w.fly_until_landed(L, t_end=90.0)
    assert w.jolts and w.contact == "deck", (w.jolts, w.contact)
    t_kick = w.jolts[0][0]
    assert any(tr[2] == Phase.FINAL and tr[0] <= t_kick for tr in L.transitions), L.transitions  # kicked in FINAL
    assert w.contact_t > t_kick + 0.3, (w.contact_t, t_kick)  # the kick came well above the deck
    assert _t_landed(L) >= w.contact_t, (L.transitions[-3:], w.contact_t)  # no LANDED before contact
