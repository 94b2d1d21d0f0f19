"""Camera models (4.3)-(4.9) and the shipped camera configs."""

import math

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from config.loader import ConfigError
from sitl.camera import load_camera_config, project_points
from vision import CameraModel, load_camera

CAMERAS = ["thesis65", "ueye752", "fisheye752", "hd1280"]


def test_pinhole_projection_is_the_thesis_equations():
    cam = CameraModel(model="pinhole", fx_px=400, fy_px=410, cx_px=300, cy_px=200, dist=(-0.2, 0.05, 0.001, -0.002, 0.0))
    p = np.array([[0.3, -0.2, 2.0]])
    x, y = 0.15, -0.1  # (4.3), (4.4)
    r2 = x * x + y * y  # (4.5)
    k1, k2, p1, p2 = -0.2, 0.05, 0.001, -0.002
    xd = x * (1 + k1 * r2 + k2 * r2**2) + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)  # (4.6)
    yd = y * (1 + k1 * r2 + k2 * r2**2) + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y  # (4.7)
    assert cam.project(p)[0] == pytest.approx([400 * xd + 300, 410 * yd + 200], abs=1e-9)  # (4.8), (4.9)
    ref, _ = cv2.projectPoints(p, np.zeros(3), np.zeros(3), cam.K, cam.D)
    assert cam.project(p)[0] == pytest.approx(ref.reshape(2), abs=1e-9)


def test_fisheye_matches_opencv_and_works_past_90_deg():
    cam, _ = load_camera("fisheye752")
    rng = np.random.default_rng(0)
    p = np.column_stack([rng.uniform(-1, 1, 50), rng.uniform(-1, 1, 50), rng.uniform(0.3, 2, 50)])
    ref, _ = cv2.fisheye.projectPoints(p.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), cam.K, cam.D)
    assert np.allclose(cam.project(p), ref.reshape(-1, 2), atol=1e-6)
    side = cam.project(np.array([[1.0, 0.0, -0.05]]))[0]  # 93 deg off-axis: still in the 180+ deg image
    assert np.isfinite(side).all() and side[0] > cam.cx_px + 0.9 * cam.fx_px * math.pi / 2


@pytest.mark.parametrize("name", CAMERAS)
def test_undistort_round_trip_and_matches_sitl_projection(name):
    cam, _ = load_camera(name)
    rng = np.random.default_rng(1)
    uv = np.column_stack([rng.uniform(20, cam.width_px - 20, 200), rng.uniform(20, cam.height_px - 20, 200)])
    xn = cam.undistort_points(uv)
    if cam.model == "fisheye":  # beyond 90 deg off-axis there is no normalized coordinate: NaN, not garbage
        r = np.hypot((uv[:, 0] - cam.cx_px) / cam.fx_px, (uv[:, 1] - cam.cy_px) / cam.fy_px)
        far = r > 1.62
        assert np.isnan(xn[far]).all() and np.isfinite(xn[r < 1.45]).all()
        uv, xn = uv[r < 1.45], xn[r < 1.45]
    back = cam.project(np.column_stack([xn, np.ones(len(xn))]))
    assert np.max(np.abs(back - uv)) < 1e-3
    # the renderer's own (duplicated) projection agrees with vision's
    sim_cam = load_camera_config(name)
    p = np.column_stack([xn, np.ones(len(xn))]) * 3.0
    assert np.max(np.abs(project_points(sim_cam, p) - cam.project(p))) < 1e-6


def test_behind_pinhole_is_nan_and_in_image():
    cam = CameraModel()
    out = cam.project(np.array([[0, 0, -1.0], [0, 0, 1.0]]))
    assert np.isnan(out[0]).all() and cam.in_image(out).tolist() == [False, True]


def test_shipped_configs_and_default_extrinsic():
    c, ext = load_camera("ueye752")
    assert (c.width_px, c.height_px) == (752, 480)
    assert np.allclose(ext.R_q_c.as_matrix(), [[0, -1, 0], [-1, 0, 0], [0, 0, -1]])  # (4.12)
    assert np.allclose(ext.p_q_c_m, [0.06, 0, -0.09])
    t, _ = load_camera("thesis65")
    hfov = 2 * math.degrees(math.atan((t.width_px / 2) / t.fx_px))
    assert t.width_px == t.height_px and hfov == pytest.approx(65.0, abs=0.1)
    f, _ = load_camera("fisheye752")
    assert f.model == "fisheye"
    h, _ = load_camera("hd1280")
    assert (h.width_px, h.height_px) == (1280, 800)


def test_bad_camera_file_names_key(tmp_path):
    p = tmp_path / "cam.yaml"
    p.write_text("model: pinhole\nfx_px: -3\n")
    with pytest.raises(ConfigError, match="fx_px"):
        load_camera(p)
    p.write_text("model: pinhole\nR_q_c: [1, 0, 0, 0, 1, 0, 0, 0, -1]\n")
    with pytest.raises(ConfigError, match="R_q_c"):
        load_camera(p)
    p.write_text("model: fisheye\ndist: [0.1, 0.2]\n")
    with pytest.raises(ConfigError, match="dist"):
        load_camera(p)
    with pytest.raises(ConfigError, match="file not found"):
        load_camera(tmp_path / "nope.yaml")


def test_hfov_instead_of_focal_length_in_both_loaders(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("model: pinhole\nwidth_px: 640\nheight_px: 480\nhfov_deg: 90\n")
    cam, _ = load_camera(p)
    sim = load_camera_config(p)
    assert cam.fx_px == pytest.approx(320.0) and sim.fx_px == pytest.approx(320.0)
    assert cam.cx_px == pytest.approx(319.5) and sim.cy_px == pytest.approx(239.5)
    p.write_text("model: fisheye\nwidth_px: 752\nheight_px: 480\nhfov_deg: 180\n")
    assert load_camera(p)[0].fx_px == pytest.approx(376 / (math.pi / 2))
    for bad in ("model: pinhole\nhfov_deg: 185\n", "hfov_deg: 60\nfx_px: 300\n", "hfov_deg: yes\n"):
        p.write_text(bad)
        with pytest.raises(ConfigError, match="hfov_deg"):
            load_camera(p)
        with pytest.raises(ConfigError, match="hfov_deg"):
            load_camera_config(p)
