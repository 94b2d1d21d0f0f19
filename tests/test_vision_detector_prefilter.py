"""vision.detector.gaussian_blur: cv2.GaussianBlur's filter at half the cost (the detector's pre-blur)."""

import cv2
import numpy as np
import pytest

from vision.detector import TagDetector, DetectorConfig, gaussian_blur


def _image(seed=0, shape=(480, 480)):
    rng = np.random.default_rng(seed)
    img = cv2.GaussianBlur(np.clip(rng.normal(120, 50, shape), 0, 255).astype(np.uint8), (0, 0), 2.0)
    img[100:200, 150:260] = 10  # hard edges, as a tag's
    img[130:170, 180:230] = 245
    return cv2.add(img, rng.integers(0, 8, shape, dtype=np.uint8))


@pytest.mark.parametrize("sigma", [0.5, 0.8, 1.0, 1.2, 1.6, 2.4])
def test_gaussian_blur_is_cv2_gaussianblur_up_to_rounding(sigma):
    img = _image()
    for sub in (img, img[37:301, 55:390]):  # the whole frame and a (non-contiguous) window
        ref = cv2.GaussianBlur(sub, (0, 0), sigma)
        out = gaussian_blur(sub, sigma)
        assert out.dtype == np.uint8 and out.shape == sub.shape
        d = np.abs(out.astype(int) - ref.astype(int))
        assert d.max() <= 1 and np.mean(d > 0) < 0.04  # float vs fixed-point rounding only


def test_prefiltered_detection_still_finds_the_rendered_pad():
    from scipy.spatial.transform import Rotation

    from sitl.camera import CameraSim

    img = CameraSim("thesis65", "default", np.random.default_rng(2)).render_from_body(
        Rotation.identity(), np.array([0.1, 0.0, 6.0]), Rotation.identity(), np.zeros(3), t_s=0.0)
    det = TagDetector(DetectorConfig())
    plain = det.detect(img, None, 2.0, prefilter=False)
    blurred = det.detect(img, None, 2.0, prefilter=True)
    assert {d.tag_id for d in blurred} >= {d.tag_id for d in plain} and blurred
    ref = {d.tag_id: d.corners_px for d in plain}
    for d in blurred:
        if d.tag_id in ref:
            assert np.abs(d.corners_px - ref[d.tag_id]).max() < 0.5
