"""The demo's evaluation math: true P_r in Q0 and estimate-minus-truth on the autopilot clock."""

from __future__ import annotations

import math

import numpy as np
import pytest

from harness.demo_plot import errors, true_rel_q0


def _truth(yaw: float) -> dict:
    t = np.linspace(0.0, 10.0, 101)
    w, z = math.cos(yaw / 2), math.sin(yaw / 2)
    return {
        "t": t,
        "p": np.column_stack([t, np.zeros_like(t), np.full_like(t, 5.0)]),
        "pad_p": np.column_stack([t + 1.0, np.full_like(t, 2.0), np.full_like(t, 0.3)]),
        "q": np.tile([w, 0.0, 0.0, z], (len(t), 1)),
    }


def test_true_rel_in_q0_rotates_by_yaw() -> None:
    tr = true_rel_q0(_truth(math.pi / 2))  # facing north: Q0 x = north, y = west
    assert tr[0] == pytest.approx([2.0, -1.0, -4.7])
    assert true_rel_q0(_truth(0.0))[0] == pytest.approx([1.0, 2.0, -4.7])


def test_errors_map_record_time_through_the_timesync_offset() -> None:
    truth = _truth(0.0)
    est = {"t": np.array([100.0, 102.0, 200.0]), "rel": np.array([[1.1, 2.0, -4.7], [1.0, 1.8, -4.6], [9, 9, 9]]),
           "offset_s": -98.0, "phase_t": np.zeros(0), "phases": []}
    t_ap, err = errors(truth, est)
    assert t_ap == pytest.approx([2.0, 4.0])  # the sample outside the truth span is dropped
    assert err == pytest.approx(np.array([[0.1, 0.0, 0.0], [0.0, -0.2, 0.1]]))
    est["offset_s"] = None  # TIMESYNC never converged: nothing to compare
    assert len(errors(truth, est)[0]) == 0
