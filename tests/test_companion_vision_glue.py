"""A bare calibration file needs the camera mount spelled out: a guessed T_C^Q is a silent wrong answer."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from companion import vision_glue
from companion.config import CompanionConfig
from config.loader import ConfigError

ROS_YAML = """image_width: 752
image_height: 480
camera_name: cam
camera_matrix: {rows: 3, cols: 3, data: [400.0, 0.0, 376.0, 0.0, 400.0, 240.0, 0.0, 0.0, 1.0]}
distortion_model: plumb_bob
distortion_coefficients: {rows: 1, cols: 5, data: [0.0, 0.0, 0.0, 0.0, 0.0]}
"""


def _cfg(path, **cam) -> CompanionConfig:
    base = CompanionConfig()
    return dataclasses.replace(base, camera=dataclasses.replace(base.camera, calibration=str(path), **cam))


def test_bare_calibration_without_mount_is_refused(tmp_path) -> None:
    p = tmp_path / "cam.yaml"
    p.write_text(ROS_YAML)
    with pytest.raises(ConfigError, match="camera.R_q_c_rows"):
        vision_glue.load_camera_model(_cfg(p))
    with pytest.raises(ConfigError, match="rotation matrix"):
        vision_glue.load_camera_model(_cfg(p, R_q_c_rows=(1, 0, 0, 0, 1, 0, 0, 0, 2), p_q_c_m=(0, 0, 0)))


def test_bare_calibration_with_mount_uses_it(tmp_path) -> None:
    p = tmp_path / "cam.yaml"
    p.write_text(ROS_YAML)
    rows = (0.0, -1.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, -1.0)
    model, extr = vision_glue.load_camera_model(_cfg(p, R_q_c_rows=rows, p_q_c_m=(0.1, 0.0, -0.05)))
    assert model.width_px == 752
    np.testing.assert_allclose(extr.R_q_c.as_matrix(), np.array(rows).reshape(3, 3), atol=1e-12)
    np.testing.assert_allclose(extr.p_q_c_m, [0.1, 0.0, -0.05])
