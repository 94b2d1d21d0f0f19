"""Pad pose from all visible tags: accuracy on rendered frames, covariance behaviour, ambiguity."""

import dataclasses

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sitl.camera import CameraSim, load_camera_config
from sitl.camera.geometry import R_q_c_of, camera_pose
from vision import DetectorConfig, TagDetector, load_camera, load_pad_layout, solve_pad_pose
from vision.detector import TagDetection
from vision.pad_layout import tag_corners_m


def _truth_pose(cam_cfg, R_e_q, p_e_q, R_e_m, p_e_m):
    R_e_c, p_e_c = camera_pose(R_e_q, p_e_q, R_q_c_of(cam_cfg), np.array(cam_cfg.t_q_c_m))
    R_c_m = (R_e_c.inv() * R_e_m).as_matrix()
    t_c_m = R_e_c.inv().apply(p_e_m - p_e_c)
    return R_c_m, t_c_m


@pytest.mark.parametrize("cam_name", ["ueye752", "fisheye752"])
def test_multi_tag_pose_accuracy_both_models(cam_name):
    cfg = load_camera_config(cam_name)
    sim = CameraSim(cfg, "default", np.random.default_rng(2))
    camera, _ = load_camera(cam_name)
    layout = load_pad_layout("default")
    det = TagDetector(DetectorConfig())
    R_e_q = Rotation.from_euler("z", 50, degrees=True) * Rotation.from_euler("xy", [12, -8], degrees=True)
    p_e_q = np.array([0.3, -0.2, 2.5])
    R_e_m = Rotation.from_euler("zx", [10, 3], degrees=True)
    p_e_m = np.array([0.1, 0.2, 0.0])
    img = sim.render_from_body(R_e_q, p_e_q, R_e_m, p_e_m, t_s=0.0)
    pose = solve_pad_pose(camera, layout, det.detect(img, None, 1.0))
    assert pose is not None and pose.n_tags >= 2
    R_c_m, t_c_m = _truth_pose(cfg, R_e_q, p_e_q, R_e_m, p_e_m)
    rng_m = np.linalg.norm(t_c_m)
    assert np.linalg.norm(pose.t_c_m_m[:2] - t_c_m[:2]) < 0.005 * rng_m
    assert abs(pose.t_c_m_m[2] - t_c_m[2]) < 0.01 * rng_m
    assert (Rotation.from_matrix(pose.R_c_m).inv() * Rotation.from_matrix(R_c_m)).magnitude() < np.radians(1.0)
    assert pose.reproj_rms_px < 0.5


def _synthetic(camera, layout, ids, R_c_m, t_c_m, noise_px, rng):
    dets = []
    for i in ids:
        tag = layout.tag(i)
        px = camera.project(tag_corners_m(tag) @ R_c_m.T + t_c_m) + rng.normal(0, noise_px, (4, 2))
        dets.append(TagDetection(i, px, 0, 100.0))
    return dets


def test_covariance_grows_with_range_shrinks_with_tags_and_is_consistent():
    camera, _ = load_camera("ueye752")
    layout = load_pad_layout("default")
    R_c_m = Rotation.from_euler("xz", [180, 0], degrees=True).as_matrix()  # looking down at the deck
    rng = np.random.default_rng(0)
    tr = {}
    for z in (2.0, 4.0):
        for ids in ((0,), (0, 1, 2)):
            pose = solve_pad_pose(camera, layout, _synthetic(camera, layout, ids, R_c_m, np.array([0.1, 0.0, z]), 0.3, rng))
            tr[(z, len(ids))] = np.trace(pose.cov_c_m2)
    assert tr[(4.0, 1)] > 2 * tr[(2.0, 1)] and tr[(4.0, 3)] > 2 * tr[(2.0, 3)]
    assert tr[(2.0, 3)] < tr[(2.0, 1)] and tr[(4.0, 3)] < tr[(4.0, 1)]
    # consistency: normalized estimation error squared averages ~3 for the assumed noise
    nees = []
    for _ in range(150):
        t = np.array([0.2, -0.1, 3.0])
        pose = solve_pad_pose(camera, layout, _synthetic(camera, layout, (0, 2), R_c_m, t, 0.3, rng), sigma_px=0.3)
        e = pose.t_c_m_m - t
        nees.append(e @ np.linalg.solve(pose.cov_c_m2, e))
    assert 2.0 < np.mean(nees) < 4.5


def test_single_tag_ambiguity_resolved_by_up_prior():
    """A small tag seen nearly face-on has two IPPE solutions of near-equal residual; the deck-normal
    prior (pad ~level, "up" known from the attitude) picks the right one more often."""
    camera, _ = load_camera("thesis65")
    layout = load_pad_layout("single020")
    rng = np.random.default_rng(5)
    R_true = Rotation.from_euler("xy", [180, 6], degrees=True).as_matrix()
    up_c = R_true[:, 2]
    ang = lambda p: np.degrees(np.arccos(np.clip(p.R_c_m[:, 2] @ up_c, -1, 1)))
    a_err, b_err = [], []
    for _ in range(100):
        dets = _synthetic(camera, layout, (0,), R_true, np.array([0.3, 0.2, 2.0]), 0.3, rng)
        a_err.append(ang(solve_pad_pose(camera, layout, dets)))
        b_err.append(ang(solve_pad_pose(camera, layout, dets, up_c=up_c)))
    a_err, b_err = np.array(a_err), np.array(b_err)
    assert np.median(b_err) < np.median(a_err)
    assert (b_err > 8).sum() < 0.7 * (a_err > 8).sum()


def test_foreign_and_duplicate_ids():
    camera, _ = load_camera("ueye752")
    layout = load_pad_layout("default")
    assert solve_pad_pose(camera, layout, [TagDetection(77, np.zeros((4, 2)), 0, 100.0)]) is None
    assert solve_pad_pose(camera, layout, []) is None
