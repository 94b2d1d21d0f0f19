"""The harness camera runs OpenCV single-threaded (HarnessCamera ``opencv_threads``): that must not
change any image or detection, and the setting must be applied (or left alone when asked)."""

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from harness.camera import OPENCV_THREADS, HarnessCamera
from sitl.camera import CameraSim
from sitl.scenario import load_scenario
from sitl.world import World
from vision import Frame, PadTracker, load_camera, load_pad_layout


@pytest.fixture
def restore_threads():
    n = cv2.getNumThreads()
    yield
    cv2.setNumThreads(n)


def _frames_and_observations(cam: str, homographies: bool):
    sim = CameraSim(cam, "default", np.random.default_rng(4), ground_variants=1, homographies=homographies)
    camera, ext = load_camera(cam)
    trk = PadTracker(camera, load_pad_layout("default"), None, ext.R_q_c, ext.p_q_c_m)
    out = []
    for k, z in enumerate((0.6, 1.5, 3.0, 7.0, 15.0)):
        R_e_q = Rotation.from_euler("xyz", [0.04 * k, -0.03, 0.5 * k])
        img = sim.render_from_body(R_e_q, np.array([0.2, -0.1 * k, z]), Rotation.identity(), np.zeros(3), t_s=0.0)
        obs = trk.process(Frame(k, 0.0, img), R_e_q, None)  # no prediction: a pre-blurred full-frame search
        out.append((img, getattr(obs, "p_rel_q0_m", None)))
    return out


@pytest.mark.parametrize("cam,homographies", [("thesis65", True), ("thesis65", False), ("ueye752", True)])
def test_images_and_detections_do_not_depend_on_the_opencv_thread_count(cam, homographies, restore_threads):
    cv2.setNumThreads(1)
    one = _frames_and_observations(cam, homographies)
    cv2.setNumThreads(2)
    two = _frames_and_observations(cam, homographies)
    assert sum(p is not None for _, p in one) >= 4
    for (ia, pa), (ib, pb) in zip(one, two):
        assert np.array_equal(ia, ib)
        assert (pa is None and pb is None) or np.array_equal(pa, pb)


def test_rendered_harness_camera_sets_the_thread_count_and_none_leaves_it(restore_threads):
    sc = load_scenario("thesis")
    world = World(sc, 1)
    cv2.setNumThreads(2)
    HarnessCamera("synthetic", sc, world, np.random.default_rng(0))
    assert cv2.getNumThreads() == 2  # the synthetic camera uses no OpenCV: untouched
    HarnessCamera("rendered", sc, world, np.random.default_rng(0), opencv_threads=None)
    assert cv2.getNumThreads() == 2
    HarnessCamera("rendered", sc, world, np.random.default_rng(0))
    assert cv2.getNumThreads() == OPENCV_THREADS == 1
