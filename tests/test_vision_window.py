"""Image windowing (4.2.2), (4.10)-(4.11)."""

import numpy as np
from scipy.spatial.transform import Rotation

from vision import CameraModel, WindowConfig, compute_window, predicted_in_camera

CAM = CameraModel(width_px=752, height_px=480, fx_px=430, fy_px=430, cx_px=375.5, cy_px=239.5)
FIXED = WindowConfig(adaptive=False)
THESIS = WindowConfig(adaptive=False, shift_inside=False)  # 4.2.2 as written: clamp, 85 % rule


def test_centred_on_reprojection_with_thesis_size():
    p = np.array([0.5, -0.3, 5.0])
    u, v = CAM.project(p.reshape(1, 3))[0]
    w = compute_window(CAM, p, FIXED)
    assert (w.x1 - w.x0, w.y1 - w.y0) in {(376, 240), (377, 240), (376, 241), (377, 241)}
    assert abs((w.x0 + w.x1) / 2 - u) <= 1 and abs((w.y0 + w.y1) / 2 - v) <= 1


def test_thesis_rule_clamped_when_small_shift_full_frame_below_85_percent():
    # centre near the left edge: clamped side keeps > 85 % -> still a window
    u_target = 188 - 0.1 * 376  # loses 10 % of the width
    p = np.array([(u_target - CAM.cx_px) / CAM.fx_px, 0.0, 1.0]) * 4.0
    w = compute_window(CAM, p, THESIS)
    assert w is not None and w.x0 == 0 and w.x1 - w.x0 >= 0.85 * 376
    u_target = 188 - 0.2 * 376  # loses 20 %: the thesis processes the whole image
    p = np.array([(u_target - CAM.cx_px) / CAM.fx_px, 0.0, 1.0]) * 4.0
    assert compute_window(CAM, p, THESIS) is None
    assert compute_window(CAM, p, WindowConfig(adaptive=False, min_fraction=0.5, shift_inside=False)) is not None


def test_window_crossing_the_border_is_shifted_inside_keeping_its_size():
    for u_target, v_target in ((188 - 0.2 * 376, 240.0), (752 - 30.0, 240.0), (376.0, 5.0), (3.0, 470.0)):
        p = np.array([(u_target - CAM.cx_px) / CAM.fx_px, (v_target - CAM.cy_px) / CAM.fy_px, 1.0]) * 4.0
        ideal = compute_window(CAM, p, WindowConfig(adaptive=False, min_fraction=0.0, shift_inside=False))
        w = compute_window(CAM, p, FIXED)
        assert w is not None, (u_target, v_target)
        assert 0 <= w.x0 and w.x1 <= 752 and 0 <= w.y0 and w.y1 <= 480
        assert w.x1 - w.x0 in (376, 377) and w.y1 - w.y0 in (240, 241)  # not shrunk
        # everything the clamped window covered is still covered (nothing near the prediction is lost)
        assert w.x0 <= ideal.x0 and ideal.x1 <= w.x1 and w.y0 <= ideal.y0 and ideal.y1 <= w.y1
        assert w.x0 <= u_target < w.x1 and w.y0 <= v_target < w.y1


def test_predicted_centre_out_of_view_is_the_whole_frame():
    p = np.array([(-20.0 - CAM.cx_px) / CAM.fx_px, 0.0, 1.0]) * 4.0  # 20 px left of the image
    assert compute_window(CAM, p, FIXED) is None


def test_no_prediction_behind_camera_or_nan_is_full_frame():
    assert compute_window(CAM, None, FIXED) is None
    assert compute_window(CAM, np.array([0.0, 0.0, -3.0]), FIXED) is None
    assert compute_window(CAM, np.array([np.nan, 0.0, 3.0]), FIXED) is None
    assert compute_window(CAM, np.array([50.0, 0.0, 1.0]), FIXED) is None  # far outside the image


def test_requested_size_is_capped_and_floored():
    cfg = WindowConfig(min_size_px=96)
    p = np.array([0.0, 0.0, 10.0])
    w = compute_window(CAM, p, cfg, size_px=(150.0, 150.0))
    assert 150 <= w.x1 - w.x0 <= 151 and 150 <= w.y1 - w.y0 <= 151
    w = compute_window(CAM, p, cfg, size_px=(10.0, 10.0))
    assert w.x1 - w.x0 >= 96
    w = compute_window(CAM, p, cfg, size_px=(5000.0, 5000.0))
    assert w.x1 - w.x0 <= 377 and w.y1 - w.y0 <= 241


def test_prediction_rotated_into_camera_by_attitude_4_2():
    R_q_c = np.array([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
    p_q_c = np.array([0.06, 0.0, -0.09])
    # level, any yaw: a pad straight below the CG is 0.06 m behind the camera, 0.09 m less deep
    for yaw in (0.0, 1.0):
        p_c = predicted_in_camera(Rotation.from_euler("z", yaw), R_q_c, p_q_c, np.array([0.0, 0.0, -5.0]))
        assert np.allclose(p_c, [0.0, 0.06, 4.91])
    # nose down by 10 deg (+rotation about FLU y): the point below is now ahead of the body,
    # x_q = 5 sin 10 deg = 0.87 m; camera y = -x_body, so it moves toward the image top
    R = Rotation.from_euler("y", 10, degrees=True)
    p_c = predicted_in_camera(R, R_q_c, p_q_c, np.array([0.0, 0.0, -5.0]))
    assert np.allclose(p_c[1], -(5 * np.sin(np.radians(10)) - 0.06), atol=1e-9)


def test_matrix_to_quat_matches_scipy_on_all_branches():
    from vision.compensation import matrix_to_quat_xyzw

    rng = np.random.default_rng(0)
    mats = [Rotation.from_rotvec(v).as_matrix() for v in rng.normal(0, 2.0, (200, 3))]
    mats += [np.diag([1.0, -1.0, -1.0]), np.diag([-1.0, 1.0, -1.0]), np.diag([-1.0, -1.0, 1.0]), np.eye(3)]
    for M in mats:
        q = matrix_to_quat_xyzw(M)
        assert (Rotation.from_quat(q).inv() * Rotation.from_matrix(M)).magnitude() < 1e-9
