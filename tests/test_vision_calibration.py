"""Calibration import: OpenCV YAML and ROS camera_info, pinhole and fisheye; clear errors."""

import cv2
import numpy as np
import pytest

from config.loader import ConfigError
from vision.calibration import load_calibration

K = np.array([[431.2, 0, 377.1], [0, 430.8, 238.4], [0, 0, 1.0]])


def _opencv_file(path, D, model=None):
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write("image_width", 752)
    fs.write("image_height", 480)
    fs.write("camera_matrix", K)
    fs.write("distortion_coefficients", np.asarray(D, float).reshape(-1, 1))
    if model:
        fs.write("distortion_model", model)
    fs.release()
    return path


def test_opencv_pinhole(tmp_path):
    cam = load_calibration(_opencv_file(tmp_path / "c.yaml", [-0.25, 0.07, 0.001, -0.0003, -0.008]))
    assert cam.model == "pinhole" and (cam.width_px, cam.height_px) == (752, 480)
    assert np.allclose(cam.K, K) and cam.dist == pytest.approx((-0.25, 0.07, 0.001, -0.0003, -0.008))


def test_opencv_fisheye_by_field_or_argument(tmp_path):
    cam = load_calibration(_opencv_file(tmp_path / "f.yaml", [0.01, -0.02, 0.003, 0.0], "fisheye"))
    assert cam.model == "fisheye" and len(cam.dist) == 4
    cam2 = load_calibration(_opencv_file(tmp_path / "g.yaml", [0.01, -0.02, 0.003, 0.0]), model="fisheye")
    assert cam2.model == "fisheye"
    with pytest.raises(ConfigError, match="ambiguous"):  # 4 coefficients, no model: no guessing
        load_calibration(_opencv_file(tmp_path / "h.yaml", [0.01, -0.02, 0.003, 0.0]))
    assert load_calibration(_opencv_file(tmp_path / "i.yaml", [0.01, -0.02, 0.003, 0.0]), model="pinhole").model == "pinhole"


ROS = """image_width: 752
image_height: 480
camera_name: ueye
camera_matrix:
  rows: 3
  cols: 3
  data: [431.2, 0, 377.1, 0, 430.8, 238.4, 0, 0, 1]
distortion_model: {model}
distortion_coefficients:
  rows: 1
  cols: {n}
  data: {d}
rectification_matrix:
  rows: 3
  cols: 3
  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]
projection_matrix:
  rows: 3
  cols: 4
  data: [431.2, 0, 377.1, 0, 0, 430.8, 238.4, 0, 0, 0, 1, 0]
"""


def test_ros_plumb_bob_and_equidistant(tmp_path):
    p = tmp_path / "ros.yaml"
    p.write_text(ROS.format(model="plumb_bob", n=5, d="[-0.25, 0.07, 0.001, -0.0003, 0.0]"))
    cam = load_calibration(p)
    assert cam.model == "pinhole" and cam.name == "ueye" and np.allclose(cam.K, K)
    p.write_text(ROS.format(model="equidistant", n=4, d="[0.01, -0.02, 0.003, 0.0]"))
    cam = load_calibration(p)
    assert cam.model == "fisheye" and cam.dist == pytest.approx((0.01, -0.02, 0.003, 0.0))


@pytest.mark.parametrize(
    "text, words",
    [
        ("just: text\n", "image_width"),
        ("- a\n- b\n", "mapping"),
        ("image_width: [\n", "invalid YAML"),
        (ROS.format(model="plumb_bob", n=3, d="[1, 2, 3]"), "coefficients"),
        (ROS.format(model="equidistant", n=5, d="[0, 0, 0, 0, 0]"), "fisheye model expects 4"),
        (ROS.format(model="weird", n=5, d="[0, 0, 0, 0, 0]"), "unknown distortion model"),
        (ROS.format(model="plumb_bob", n=5, d="[0, 0, 0, 0, 0]").replace("image_width: 752", "image_width: -4"), "image_width"),
        (ROS.format(model="plumb_bob", n=5, d="[0, 0, 0, 0, 0]").replace("data: [431.2, 0, 377.1, 0, 430.8", "data: [431.2, 0, 377.1, 0"), "camera_matrix"),
    ],
)
def test_bad_files_raise_config_error_naming_the_problem(tmp_path, text, words):
    p = tmp_path / "bad.yaml"
    p.write_text(text)
    with pytest.raises(ConfigError) as ei:
        load_calibration(p)
    assert str(p) in str(ei.value) and words in str(ei.value) and "\n" not in str(ei.value)


def test_missing_unreadable_and_garbage_opencv(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        load_calibration(tmp_path / "missing.yaml")
    b = tmp_path / "bin.yaml"
    b.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(ConfigError):
        load_calibration(b)
    g = tmp_path / "g.yaml"
    g.write_text("%YAML:1.0\ncamera_matrix: !!opencv-matrix\n   rows: 3\n   cols: [\n")
    with pytest.raises(ConfigError):
        load_calibration(g)
    h = tmp_path / "h.yaml"
    h.write_text("%YAML:1.0\n---\nimage_width: 752\nimage_height: 480\n")
    with pytest.raises(ConfigError, match="camera_matrix"):
        load_calibration(h)
