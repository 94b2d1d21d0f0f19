"""Rendezvous (3.4)-(3.6) against geometry, and the recompute / pursuit rules."""

import math

import numpy as np
import pytest

from guidance.params import RendezvousParams
from guidance.rendezvous import RendezvousController, solve_rendezvous


def _check_meets(p_q, p_s, v_s, v_m, sol):
    # Both arrive at P_d at t_r: the quadrotor at speed v_m on heading xi, the target at v_s.
    p_quad = np.asarray(p_q) + sol.t_r_s * v_m * np.array([math.cos(sol.heading_rad), math.sin(sol.heading_rad)])
    p_tgt = np.asarray(p_s) + sol.t_r_s * np.asarray(v_s)
    assert np.allclose(p_quad, sol.p_d_e_m, atol=1e-6)
    assert np.allclose(p_tgt, sol.p_d_e_m, atol=1e-6)
    assert np.isclose(np.linalg.norm(sol.v_m_e_mps), v_m)


@pytest.mark.parametrize("seed", range(40))
def test_random_geometry_intercepts_at_the_same_time(seed):
    rng = np.random.default_rng(seed)
    p_q = rng.uniform(-100, 100, 2)
    p_s = rng.uniform(-100, 100, 2)
    v_m = rng.uniform(3, 10)
    v_s = rng.uniform(-1, 1, 2) * v_m * 0.6
    sol = solve_rendezvous(p_q, p_s, v_s, v_m)
    assert sol.feasible and sol.t_r_s > 0
    _check_meets(p_q, p_s, v_s, v_m, sol)
    # Smallest positive time: equals the smallest positive root of |d + v_s t| = v_m t.
    d = p_s - p_q
    a = v_s @ v_s - v_m**2
    b = 2 * d @ v_s
    c = d @ d
    roots = np.roots([a, b, c])
    t_min = min(r.real for r in roots if abs(r.imag) < 1e-9 and r.real > 0)
    assert sol.t_r_s == pytest.approx(t_min, rel=1e-6)


def test_head_on_and_tail_chase_cases():
    sol = solve_rendezvous([0, 0], [100, 0], [-5, 0], 5.0)  # head on: close at 10 m/s
    assert sol.t_r_s == pytest.approx(10.0) and np.allclose(sol.p_d_e_m, [50, 0])
    sol = solve_rendezvous([0, 0], [100, 0], [2, 0], 6.0)  # chase: close at 4 m/s
    assert sol.t_r_s == pytest.approx(25.0) and np.allclose(sol.p_d_e_m, [150, 0])


def test_slower_quadrotor_can_still_meet_an_approaching_target_with_the_earliest_time():
    # v_m < |v_s| but the target comes towards us: two intercepts, keep the first.
    p_q, p_s, v_s, v_m = np.array([0.0, 0.0]), np.array([100.0, 20.0]), np.array([-8.0, 0.0]), 4.0
    sol = solve_rendezvous(p_q, p_s, v_s, v_m)
    assert sol.feasible
    _check_meets(p_q, p_s, v_s, v_m, sol)
    assert "target speed" in sol.reason


def test_no_intercept_when_target_outruns_us_says_so_and_pursues():
    sol = solve_rendezvous([0, 0], [50, 0], [8, 0], 5.0)
    assert not sol.feasible
    assert math.isinf(sol.t_r_s)
    assert "v_m 5.0 m/s <= target speed 8.0 m/s" in sol.reason and "pursu" in sol.reason
    assert np.allclose(sol.v_m_e_mps, [5.0, 0.0])  # straight at the target


def test_recompute_only_every_period_and_only_if_moved():
    p = RendezvousParams(recompute_period_s=5.0, recompute_min_shift_m=5.0)
    c = RendezvousController(p, 1.6, np.array([0.1, 0.1, 0.15]))
    assert c.maybe_resolve(0.0, np.zeros(3), np.array([100.0, 0, 0]), np.array([0.0, 1.0, 0]))
    first = c.solution
    # Too early: not even recomputed.
    assert not c.maybe_resolve(1.0, np.zeros(3), np.array([100.0, 30, 0]), np.array([0.0, 1.0, 0]))
    assert c.solution is first
    # Later, the point moved by < 5 m: kept.
    assert not c.maybe_resolve(5.0, np.zeros(3), np.array([101.0, 0.5, 0]), np.array([0.0, 1.0, 0]))
    assert c.solution is first
    # Later, moved by much more: adopted.
    assert c.maybe_resolve(10.0, np.zeros(3), np.array([100.0, 40, 0]), np.array([0.0, 1.0, 0]))
    assert c.solution is not first


def test_controller_flies_the_course_in_a_point_mass_model():
    p = RendezvousParams()
    c = RendezvousController(p, 1.6, np.zeros(3))
    pos, vel = np.zeros(2), np.zeros(2)
    c.maybe_resolve(0.0, np.r_[pos, 0], np.array([80.0, 60.0, 0]), np.zeros(3))
    dt = 0.05
    for _ in range(int(30 / dt)):
        a = c.update(dt, pos, vel)
        vel = vel + a * dt
        pos = pos + vel * dt
    # along the course at v_m, little cross-track error
    h = np.array([0.8, 0.6])
    assert vel @ h == pytest.approx(p.v_m_mps, abs=0.2)
    assert abs(c.errors(pos, vel)[1]) < 0.5
