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


def test_flat_blur_smooths_flat_areas_and_leaves_edges_alone():
    from vision.detector import flat_blur

    rng = np.random.default_rng(4)
    img = np.clip(rng.normal(180, 2.0, (120, 160)), 0, 255).astype(np.uint8)  # a noisy flat deck
    img[40:80, 50:110] = 20  # a dark square: hard edges, as a tag's border
    out = flat_blur(img, 0.8, 20.0)
    assert out.dtype == np.uint8 and out.shape == img.shape
    span = cv2.dilate(img, np.ones((3, 3), np.uint8)).astype(int) - cv2.erode(img, np.ones((3, 3), np.uint8))
    edge = span > 20
    assert edge.any() and np.array_equal(out[edge], img[edge])  # every pixel near an edge is its own
    flat = (slice(5, 30), slice(5, 150))
    assert out[flat].std() < 0.6 * img[flat].std()  # the noise on the flat deck is smoothed
    assert np.array_equal(flat_blur(img, 0.8, 255.0), gaussian_blur(img, 0.8))  # nothing is an edge: plain blur


def test_flat_prefilter_keeps_small_tags_and_their_corners():
    """A window with small tags (the ones the plain pre-blur loses or softens): the flat-area blur
    finds the same tags with the same corners (within a tenth of a pixel or so) as no filter."""
    from scipy.spatial.transform import Rotation

    from sitl.camera import CameraSim
    from vision import load_camera
    from vision.compensation import predicted_in_camera
    from sitl.camera.geometry import true_p_rel_q0
    from vision import PadTracker, load_pad_layout
    from vision.window import compute_window

    camera, ext = load_camera("ueye752")
    trk = PadTracker(camera, load_pad_layout("default"), None, ext.R_q_c, ext.p_q_c_m)
    sim = CameraSim("ueye752", "default", np.random.default_rng(5))
    n_tags = n_windows = 0
    for h in np.geomspace(1.0, 20.0, 25):
        R = Rotation.from_euler("xy", [0.05, -0.04])
        p_e_q = np.array([0.05, -0.1, h])
        img = sim.render_from_body(R, p_e_q, Rotation.identity(), np.zeros(3), t_s=0.0)
        p_c = predicted_in_camera(R.as_matrix(), trk.R_q_c, trk.p_q_c_m, true_p_rel_q0(R, p_e_q, np.zeros(3)))
        size, dec, blur = trk._plan(p_c)
        if blur or dec > trk.cfg.track_flat_max_decimate:
            continue  # the plain pre-blur's windows (big tags), or coarse ones the flat blur is not used on
        n_windows += 1
        roi = compute_window(camera, p_c, trk.cfg.window, size).roi
        plain = {d.tag_id: d.corners_px for d in trk.detector.detect(img, roi, dec)}
        flat = {d.tag_id: d.corners_px for d in trk.detector.detect(img, roi, dec, flat_prefilter=True)}
        assert plain and set(flat) == set(plain), h
        for i, c in plain.items():
            assert np.abs(flat[i] - c).max() < 0.15, (h, i)  # half the corner noise the pose assumes (0.3 px)
        n_tags += len(plain)
    assert n_windows >= 4 and n_tags >= 5
