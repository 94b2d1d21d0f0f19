"""The detector's CPU cuts (issue 13) change no result: each fast path equals the plain formula bit for bit.

A committed landing campaign was flown with this tracker, so its observations must not move by even one
ulp: these tests compare bytes, not tolerances.
"""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from estimation.measurements import PadObservation
from sitl.camera import CameraSim, load_camera_config
from vision import Frame, PadTracker, load_camera, load_pad_layout, solve_pad_pose
from vision.compensation import R_q0_q, compensate, matrix_to_quat_xyzw, predicted_in_camera
from vision.pose import _rms


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()


def test_compensation_with_the_callers_R_q0_q_is_unchanged():
    rng = np.random.default_rng(5)
    R_q_c = np.array([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
    p_q_c = np.array([0.06, 0.0, -0.09])
    for _ in range(50):
        R_e_q = Rotation.from_euler("zyx", rng.normal(0, [2.0, 0.3, 0.3])).as_matrix()
        R_c_m = Rotation.random(random_state=int(rng.integers(1 << 30))).as_matrix()
        t = rng.normal(0, 3, 3)
        A = rng.normal(size=(3, 3))
        cov = A @ A.T
        plain = compensate(R_e_q, R_q_c, p_q_c, R_c_m, t, cov, 0.005)
        shared = compensate(R_e_q, R_q_c, p_q_c, R_c_m, t, cov, 0.005, R_q0_q_m=R_q0_q(R_e_q))
        assert all(_same(a, b) for a, b in zip(plain, shared))
        p = rng.normal(0, 5, 3)
        assert _same(predicted_in_camera(R_e_q, R_q_c, p_q_c, p),
                     predicted_in_camera(R_e_q, R_q_c, p_q_c, p, R_q0_q_m=R_q0_q(R_e_q)))


@pytest.mark.parametrize("n", [1, 4, 7, 8, 9, 16, 17, 40, 131])
def test_rms_equals_the_numpy_mean_formula(n):
    e = np.random.default_rng(n).normal(0, 0.7, (n, 2))
    assert _rms(e) == float(np.sqrt(np.mean(np.sum(e * e, axis=1))))


@pytest.mark.parametrize("cam_name", ["ueye752", "fisheye752"])
def test_tracker_observation_equals_its_parts_composed_plainly(cam_name):
    """PadTracker.process (shared R_Q0^Q, the fast Rotation, the floor matrix made once) against the
    public pieces called the plain way on the same detections: identical bytes."""
    cfg = load_camera_config(cam_name)
    sim = CameraSim(cfg, "default", np.random.default_rng(7))
    camera, ext = load_camera(cam_name)
    layout = load_pad_layout("default")
    trk = PadTracker(camera, layout, None, ext.R_q_c, ext.p_q_c_m)
    R_q_c = ext.R_q_c.as_matrix() if isinstance(ext.R_q_c, Rotation) else np.asarray(ext.R_q_c, float)
    rng = np.random.default_rng(8)
    seen = 0
    for k in range(6):
        R_e_q = Rotation.from_euler("z", rng.uniform(-3, 3)) * Rotation.from_euler("xy", rng.normal(0, 0.1, 2))
        p_e_q = np.array([*rng.normal(0, 0.3, 2), rng.uniform(1.5, 6.0)])
        img = sim.render_from_body(R_e_q, p_e_q, Rotation.identity(), np.zeros(3), t_s=0.0)
        pred = np.array([0.0, 0.0, -p_e_q[2]]) if k % 2 else None
        obs = trk.process(Frame(k, 0.1 * k, img), R_e_q, pred)
        if not isinstance(obs, PadObservation):
            continue
        seen += 1
        R = R_e_q.as_matrix()
        up_c = R_q_c.T @ R[2, :]
        pose = solve_pad_pose(camera, layout, trk.last_detections, sigma_px=trk.cfg.corner_sigma_px, up_c=up_c)
        p_rel, R_q0_m, cov = compensate(R, R_q_c, trk.p_q_c_m, pose.R_c_m, pose.t_c_m_m, pose.cov_c_m2,
                                        trk.cfg.attitude_sigma_rad)
        cov = cov + (trk.cfg.min_cov_m**2) * np.eye(3)
        assert _same(obs.p_rel_q0_m, p_rel) and _same(obs.cov_q0_m2, cov)
        assert _same(obs.R_q0_m.as_quat(), Rotation.from_quat(matrix_to_quat_xyzw(R_q0_m)).as_quat())
    assert seen >= 3
