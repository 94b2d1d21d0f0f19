"""Attitude history: slerp at capture time, None (counted) outside the buffer."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from estimation.attitude_history import AttitudeHistory
from estimation.measurements import AttitudeSample


def _yaw(deg):
    return Rotation.from_euler("z", deg, degrees=True)


def test_slerp_between_neighbours():
    h = AttitudeHistory(capacity=16)
    h.add(AttitudeSample(1.0, _yaw(10), np.zeros(3)))
    h.add(AttitudeSample(1.1, _yaw(30), np.zeros(3)))
    got = h.at(1.025)
    assert got is not None
    assert got.as_euler("zyx", degrees=True)[0] == pytest.approx(15.0, abs=1e-9)
    # exact sample times return the samples
    assert h.at(1.0).as_euler("zyx", degrees=True)[0] == pytest.approx(10.0, abs=1e-9)


def test_slerp_takes_short_way_and_is_rotation_about_fixed_axis():
    h = AttitudeHistory(max_gap_s=2.0)
    h.add_rotation(0.0, _yaw(170))
    h.add_rotation(1.0, _yaw(-170))  # 20 deg apart the short way, through 180
    assert abs(h.at(0.5).as_euler("zyx", degrees=True)[0]) == pytest.approx(180.0, abs=1e-6)
    r0 = Rotation.from_rotvec([0.3, -0.2, 0.1])
    r1 = Rotation.from_rotvec([0.5, -0.1, 0.4])
    h2 = AttitudeHistory(max_gap_s=2.0)
    h2.add_rotation(0.0, r0)
    h2.add_rotation(1.0, r1)
    rel = r0.inv() * r1
    for a in (0.2, 0.7):
        expect = r0 * Rotation.from_rotvec(rel.as_rotvec() * a)
        assert (h2.at(a).inv() * expect).magnitude() < 1e-9


def test_outside_buffer_is_none_and_counted():
    h = AttitudeHistory(capacity=8)
    assert h.at(0.0) is None
    for i in range(20):  # wraps the ring: only the last 8 remain
        h.add_rotation(i * 0.01, _yaw(i))
    assert len(h) == 8
    assert h.oldest_s == pytest.approx(0.12)
    assert h.at(0.05) is None and h.stats.miss_too_old >= 1
    assert h.at(0.5) is None and h.stats.miss_too_new == 1
    assert h.at(0.155) is not None
    t_new, R_new = h.latest()
    assert t_new == pytest.approx(0.19) and R_new.as_euler("zyx", degrees=True)[0] == pytest.approx(19.0)
    assert h.at(0.155).as_euler("zyx", degrees=True)[0] == pytest.approx(15.5, abs=1e-6)


def test_hold_tolerance_gap_and_order():
    h = AttitudeHistory(max_hold_s=0.01, max_gap_s=0.2)
    h.add_rotation(1.0, _yaw(0))
    assert h.at(1.005) is not None  # within hold
    assert h.at(1.02) is None
    assert not h.add_rotation(0.9, _yaw(5))  # out of order: rejected
    assert h.stats.rejected_out_of_order == 1
    h.add_rotation(2.0, _yaw(10))
    assert h.at(1.5) is None and h.stats.miss_gap == 1  # 1 s gap: do not interpolate across it
    assert not h.add_rotation(float("nan"), _yaw(0))


def test_one_future_stamped_sample_does_not_freeze_the_history():
    from scipy.spatial.transform import Rotation

    from estimation.attitude_history import AttitudeHistory

    h = AttitudeHistory()
    for i in range(10):
        h.add_rotation(i * 0.01, Rotation.identity())
    h.add_rotation(4000.0, Rotation.from_euler("z", 1.0))  # corrupt stamp, an hour ahead
    accepted = [h.add_rotation(0.1 + i * 0.01, Rotation.from_euler("z", 0.2)) for i in range(8)]
    assert accepted[:4] == [False] * 4 and all(accepted[4:])  # a few refused, then it starts afresh
    assert h.stats.resets == 1
    assert h.at(0.16).as_euler("ZYX")[0] == pytest.approx(0.2)
    assert h.newest_s < 1.0


def _reference_quat_at(h: AttitudeHistory, t: float):
    """The straightforward lookup: copy the ring into time order, searchsorted, slerp."""
    from estimation.attitude_history import _slerp

    idx = (np.arange(len(h)) + h._head - len(h)) % h.capacity
    ts, qs = h._t[idx], h._q[idx]
    if t < ts[0] or t > ts[-1] + h.max_hold_s:
        return None
    if t >= ts[-1]:
        return qs[-1]
    i = int(np.searchsorted(ts, t, side="right"))
    if ts[i] - ts[i - 1] > h.max_gap_s:
        return None
    return _slerp(qs[i - 1], qs[i], (t - ts[i - 1]) / (ts[i] - ts[i - 1]))


@pytest.mark.parametrize("n_added", [3, 7, 8, 13, 29])
def test_in_place_ring_search_equals_the_time_ordered_lookup(n_added):
    # capacity 8: 3 / 7 samples fill part of the ring, 8 exactly, 13 / 29 wrap it (the split runs).
    rng = np.random.default_rng(n_added)
    h = AttitudeHistory(capacity=8, max_hold_s=0.05, max_gap_s=0.3)
    t = 0.0
    for _ in range(n_added):
        t += float(rng.choice([0.02, 0.05, 0.4]))  # some gaps longer than max_gap_s
        h.add_rotation(t, Rotation.from_rotvec(rng.normal(0.0, 0.5, 3)))
    for tq in np.r_[rng.uniform(h.oldest_s - 0.1, h.newest_s + 0.1, 200), h._t[: len(h)]]:
        ref = _reference_quat_at(h, float(tq))
        got = h.quat_at(float(tq))
        if ref is None:
            assert got is None and h.at(float(tq)) is None
            continue
        assert np.array_equal(got, ref)
        assert np.array_equal(h.matrix_at(float(tq)), Rotation.from_quat(ref).as_matrix())
        assert np.array_equal(h.at(float(tq)).as_matrix(), Rotation.from_quat(ref).as_matrix())
