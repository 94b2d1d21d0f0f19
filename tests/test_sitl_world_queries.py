"""World's cheap query accessors give exactly what the full ones give."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sitl.scenario import load_scenario
from sitl.world import World


@pytest.mark.parametrize("scenario", ["thesis", "ship", "stationary"])
def test_kinematics_are_the_truth_fields(scenario: str) -> None:
    w = World(load_scenario(scenario), 5)
    w.command_attitude(Rotation.from_euler("xyz", [0.05, -0.03, 0.4]), w.hover_thrust_norm + 0.02)
    for _ in range(40):
        w.step(0.05)
        tr = w.truth()
        p, v, q, pad_p, pad_v = w.kinematics()
        for a, b in ((p, tr.p_e_m), (v, tr.v_e_mps), (q, tr.q_e_q_wxyz), (pad_p, tr.pad_p_e_m), (pad_v, tr.pad_v_e_mps)):
            assert isinstance(a, np.ndarray) and a.dtype == float
            assert np.array_equal(a, b)
    assert np.linalg.norm(w.truth().v_e_mps) > 0.1  # it moved: the comparison covered a changing state


def test_vehicle_yaw_is_vehicle_pose_heading() -> None:
    w = World(load_scenario("thesis"), 2)
    w.command_attitude(Rotation.from_euler("z", 1.0), w.hover_thrust_norm, yaw_rate_radps=0.5)
    w.step(2.0)
    for dt in (0.0, 0.0013, 0.0171, 0.5, 1.9):
        t = w.t_s - dt
        R, _ = w.vehicle_pose(t)
        assert w.vehicle_yaw(t) == pytest.approx(R.as_euler("ZYX")[0], abs=1e-12)
