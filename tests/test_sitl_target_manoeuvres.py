"""The manoeuvring targets (sitl/manoeuvres.py) do what their scenario files claim (issue 11).

Every claim is checked on the motion's POSITIONS by finite differences, not on the path's own
accel() (which would only test the code against itself), plus the pose/velocity consistency the
camera and the target GPS rely on.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sitl.scenario import load_scenario
from sitl.target import TargetMotion
from sitl.world import World

H = 0.01


def _track(tm: TargetMotion, t0: float, t1: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    ts = np.arange(t0, t1, H)
    st = [tm.state(t) for t in ts]
    p = np.array([s.p_ref_e_m[:2] for s in st])
    v = np.array([s.v_e_mps[:2] for s in st])
    psi = np.unwrap(np.array([s.yaw_rad for s in st]))
    return ts, p, v, psi


def _fd_accel(p: np.ndarray) -> np.ndarray:
    return (p[2:] - 2 * p[1:-1] + p[:-2]) / H**2


def _motion(name: str, seed: int = 1) -> TargetMotion:
    return World(load_scenario(name), seed).target


def test_weave_hard_peak_lateral_accel_is_1_mps2_and_heads_along_velocity() -> None:
    tm = _motion("weave_hard")
    ts, p, v, psi = _track(tm, 0.0, 60.0)
    a = _fd_accel(p)
    assert np.abs(a[:, 0]).max() == pytest.approx(1.0, abs=0.01)  # heading 90: lateral is -x
    assert np.abs(a[:, 1]).max() < 1e-3  # no along-track acceleration
    fd_v = (p[2:] - p[:-2]) / (2 * H)
    np.testing.assert_allclose(fd_v, v[1:-1], atol=2e-3)  # the velocity the target GPS reports is the motion's
    np.testing.assert_allclose(np.arctan2(v[:, 1], v[:, 0]), psi, atol=1e-9)
    assert _motion("weave_mild").cfg.weave_amp_m * (2 * math.pi / 12.0) ** 2 == pytest.approx(0.411, abs=1e-3)


@pytest.mark.parametrize("name,accel,v_lo,v_hi", [("accel_brake_hard", 2.0, 1.0, 5.0), ("stop_and_go_hard", 2.0, 0.0, 4.0),
                                                  ("stop_and_go_mild", 1.0, 0.0, 3.0)])
def test_speed_cycles_reach_their_speeds_at_their_acceleration(name: str, accel: float, v_lo: float, v_hi: float) -> None:
    tm = _motion(name)
    ts, p, v, psi = _track(tm, 0.0, 90.0)
    speed = np.hypot(v[:, 0], v[:, 1])
    assert speed.min() == pytest.approx(v_lo, abs=1e-6) and speed.max() == pytest.approx(v_hi, abs=1e-6)
    a = np.hypot(*_fd_accel(p).T)
    # peak = the configured braking / pulling-away acceleration (a piece boundary blurs one difference)
    assert np.percentile(a, 99.5) == pytest.approx(accel, rel=0.01) and a.max() < accel * 1.01 + 0.6
    assert np.ptp(psi) < 1e-9  # a straight road
    if v_lo == 0.0:  # it really stands: some 4 s at speed 0 each cycle
        assert (speed < 1e-9).sum() * H > 2 * 3.9
    moving = speed > 0.1
    fd_v = (p[2:] - p[:-2]) / (2 * H)
    np.testing.assert_allclose(fd_v[moving[1:-1]], v[1:-1][moving[1:-1]], atol=0.011)


def test_zigzag_hard_turns_at_30_dps_between_headings_plus_minus_45() -> None:
    tm = _motion("zigzag_hard")
    ts, p, v, psi = _track(tm, 0.0, 80.0)
    speed = np.hypot(v[:, 0], v[:, 1])
    np.testing.assert_allclose(speed, 3.0, atol=1e-9)
    rate = np.degrees(np.diff(psi)) / H
    assert np.abs(rate).max() == pytest.approx(30.0, rel=1e-6)
    hd = np.degrees(psi) - 90.0
    assert hd.max() == pytest.approx(45.0, abs=1e-6) and hd.min() == pytest.approx(-45.0, abs=1e-6)
    a = np.hypot(*_fd_accel(p).T)
    assert a.max() == pytest.approx(3.0 * math.radians(30.0), rel=0.01)  # v w in the turns
    heading_fd = np.unwrap(np.arctan2(*(np.diff(p, axis=0).T[::-1])))
    np.testing.assert_allclose(heading_fd, (psi[1:] + psi[:-1]) / 2, atol=1e-4)  # the deck points along the path


def test_random_manoeuvre_is_reproducible_for_a_seed_and_has_its_sigma() -> None:
    a1 = [_motion("random_hard", 3).state(t).p_ref_e_m.copy() for t in (5.0, 33.3, 120.0)]
    a2 = [_motion("random_hard", 3).state(t).p_ref_e_m.copy() for t in (5.0, 33.3, 120.0)]
    b = [_motion("random_hard", 4).state(t).p_ref_e_m.copy() for t in (5.0, 33.3, 120.0)]
    np.testing.assert_array_equal(np.array(a1), np.array(a2))
    assert np.abs(np.array(a1) - np.array(b)).max() > 1.0
    tm = _motion("random_hard", 3)
    ts, p, v, psi = _track(tm, 0.0, 590.0)
    a = _fd_accel(p)
    sig = tm.cfg.random_accel_sigma_mps2
    # the OU part has std sigma per axis; the pull back to the nominal velocity adds a little
    assert 0.8 * sig < float(np.std(a[:, 0])) < 1.5 * sig and 0.8 * sig < float(np.std(a[:, 1])) < 1.5 * sig
    np.testing.assert_allclose(v.mean(axis=0), [0.0, 2.0], atol=0.5)  # about the nominal 2 m/s north


def test_stamp_error_keys_move_the_harness_camera_stamps() -> None:
    from harness.camera import HarnessCamera

    sc = load_scenario("stamp_early_20")
    assert sc.camera_stamp_offset_s == -0.02 and sc.camera_stamp_jitter_s == 0.005
    w = World(sc, 1)
    cam = HarnessCamera("synthetic", sc, w, w.rng("harness_camera"))
    d = np.array([cam.stamp(10.0) - 10.0 for _ in range(2000)])
    assert d.mean() == pytest.approx(-0.02, abs=5e-4) and d.std() == pytest.approx(0.005, rel=0.1)
    w0 = World(load_scenario("thesis"), 1)
    cam0 = HarnessCamera("synthetic", load_scenario("thesis"), w0, w0.rng("harness_camera"))
    assert cam0.stamp(10.0) == 10.0  # no stamp error unless a scenario asks for one
