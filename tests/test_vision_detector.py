"""AprilTag conventions, checked against rendered ground truth (issue 4's measured traps)."""

import dataclasses

import numpy as np
import pytest
from apriltag import apriltag
from scipy.spatial.transform import Rotation

from sitl.camera import CameraSim, load_camera_config, load_pad_config, project_points
from sitl.camera.geometry import R_q_c_of, camera_pose
from vision import DetectorConfig, TagDetector, load_camera, load_pad_layout, solve_pad_pose
from vision.pad_layout import tag_corners_m


def _clean(cam_name):
    cam = load_camera_config(cam_name)
    sensor = dataclasses.replace(cam.sensor, noise_std_dn=0.0, gain_jitter=0.0, black_level=0.0)
    return dataclasses.replace(cam, sensor=sensor)


def _scene(cam, pad, R_e_q, p_e_q, R_e_m=Rotation.identity(), p_e_m=np.zeros(3)):
    sim = CameraSim(cam, pad, np.random.default_rng(0))
    R_e_c, p_e_c = camera_pose(R_e_q, p_e_q, R_q_c_of(cam), np.array(cam.t_q_c_m))
    img = sim.render(R_e_c, p_e_c, R_e_m, p_e_m, t_s=0.0)
    # ground truth corners: pad frame -> E -> C -> pixels (OpenCV pixel-centre convention)
    def truth(tag):
        p_e = R_e_m.apply(tag_corners_m(tag)) + p_e_m
        p_c = R_e_c.inv().apply(p_e - p_e_c)
        return project_points(cam, p_c)
    return img, truth


@pytest.fixture(scope="module")
def straight_down():
    cam = _clean("thesis65")
    pad = load_pad_config("single030")
    layout = load_pad_layout("single030")
    R_e_q = Rotation.from_euler("z", 20, degrees=True) * Rotation.from_euler("x", 4, degrees=True)
    img, truth = _scene(cam, pad, R_e_q, np.array([0.05, -0.03, 1.2]))
    return cam, layout, img, truth(layout.tags[0])


def test_corners_half_pixel_and_order_match_ground_truth(straight_down):
    cam, layout, img, truth = straight_down
    dets = TagDetector(DetectorConfig()).detect(img, None, 1.0)
    assert [d.tag_id for d in dets] == [0]
    err = dets[0].corners_px - truth  # same order: TL, TR, BR, BL of the printed tag
    assert np.max(np.abs(err)) < 0.25, err
    assert np.all(np.abs(err.mean(axis=0)) < 0.1), err


def test_raw_library_is_half_pixel_off_and_reversed(straight_down):
    """The traps themselves, so a binding upgrade that changes them is noticed."""
    cam, layout, img, truth = straight_down
    raw = apriltag("tag36h11", decimate=1.0).detect(img)[0]["lb-rb-rt-lt"]
    off = raw[::-1] - truth
    assert np.allclose(off.mean(axis=0), [0.5, 0.5], atol=0.15)
    # un-reversed order puts bottom-left where top-left belongs: grossly wrong
    assert np.min(np.linalg.norm(raw - 0.5 - truth, axis=1)) > 5.0


def test_window_detections_map_back_to_full_image(straight_down):
    cam, layout, img, truth = straight_down
    det = TagDetector(DetectorConfig())
    full = det.detect(img, None, 1.0)[0].corners_px
    c = truth.mean(axis=0).astype(int)
    roi = (c[0] - 100, c[1] - 90, c[0] + 110, c[1] + 95)
    win = det.detect(img, roi, 1.0)[0].corners_px
    assert np.max(np.abs(win - full)) < 0.05


@pytest.mark.parametrize("pad_yaw_deg", [0.0, 30.0, 90.0, 200.0])
def test_pad_yaw_matches_rendered_yaw(pad_yaw_deg):
    """OpenCV's DICT_APRILTAG_36h11 bitmaps are the official ones rotated 180 deg: a renderer that
    forgot would show up here as a 180 deg yaw error."""
    cam = _clean("ueye752")
    pad = load_pad_config("default")
    layout = load_pad_layout("default")
    camera, _ = load_camera("ueye752")
    R_e_m = Rotation.from_euler("z", pad_yaw_deg, degrees=True)
    R_e_q = Rotation.from_euler("z", -15, degrees=True)
    img, _ = _scene(cam, pad, R_e_q, np.array([0.0, 0.0, 3.0]), R_e_m=R_e_m)
    dets = TagDetector(DetectorConfig()).detect(img, None, 1.0)
    assert {d.tag_id for d in dets} >= {0, 2}
    pose = solve_pad_pose(camera, layout, dets)
    R_e_c = R_e_q * R_q_c_of(cam)
    R_e_m_est = R_e_c * Rotation.from_matrix(pose.R_c_m)
    assert (R_e_m_est.inv() * R_e_m).magnitude() < np.radians(1.0)


def test_min_margin_rejects_weak_decodes(straight_down):
    cam, layout, img, truth = straight_down
    assert TagDetector(DetectorConfig(min_margin=255.0)).detect(img, None, 1.0) == []


def test_decimation_snapping_and_resolution_aware_search():
    from vision.detector import snap_decimation

    assert [snap_decimation(d) for d in (1.0, 1.2, 1.5, 1.8, 2.4, 3.2, 3.6)] == [1.0, 1.0, 1.5, 2.0, 2.0, 3.0, 4.0]
    det = TagDetector(DetectorConfig())
    assert det.search_decimation(752) == 2.0 and det.search_decimation(480) == 2.0
    assert det.search_decimation(1280) == 3.0
    assert TagDetector(DetectorConfig(search_width_px=0)).search_decimation(1280) == 2.0


def test_hd1280_search_finds_big_tag_at_20m():
    cam = load_camera_config("hd1280")
    sim = CameraSim(cam, "default", np.random.default_rng(4))
    camera, ext = load_camera("hd1280")
    from vision import PadTracker
    from vision.tracker import Frame

    trk = PadTracker(camera, load_pad_layout("default"), None, ext.R_q_c, ext.p_q_c_m)
    found = 0
    for k, yaw in enumerate((0.0, 1.0, 2.0, 3.0)):
        R = Rotation.from_euler("zx", [yaw, 0.05])
        img = sim.render_from_body(R, np.array([0.5, -0.3, 20.0]), Rotation.identity(), np.zeros(3), t_s=0.0)
        found += hasattr(trk.process(Frame(k, 0.0, img), R, None), "p_rel_q0_m")
        assert trk.last_mode == "search" and trk.last_decimate == 3.0
    assert found >= 3
