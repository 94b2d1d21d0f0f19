"""The harness camera's padless-frame shortcut (issue 6 speed) is equivalent to rendering the frame.

Three links of the argument, each tested: (1) when ``CameraSim.pad_in_frame`` says no, the render
has no pad pixel and the tracker finds nothing in it; (2) skipping a frame leaves every later frame
bit-identical; (3) a tracker fed a ``BlankImage`` ends in the same state, with the same FrameMiss,
as one fed the rendered padless image.  And end to end: a rendered landing gives the same result
with and without the shortcut.
"""

import dataclasses

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from estimation.measurements import FrameMiss
from sitl.camera import CameraSim
from sitl.camera.geometry import R_q_c_of, camera_pose
from vision import BlankImage, Frame, PadTracker, TrackerConfig, load_camera, load_pad_layout

CAM = "thesis65"  # the thesis scenario's camera


def _poses(n: int, seed: int = 5):
    """Vehicle / pad poses around the view's edge: pad in view, partly, just outside, far, behind."""
    rng = np.random.default_rng(seed)
    for _ in range(n):
        h = rng.uniform(0.5, 25.0)
        tilt = rng.uniform(0.0, 0.6) if rng.uniform() < 0.9 else rng.uniform(1.5, 3.1)  # some look up
        az = rng.uniform(-np.pi, np.pi)
        R_e_q = Rotation.from_euler("z", rng.uniform(-np.pi, np.pi)) * Rotation.from_rotvec(
            tilt * np.array([np.cos(az), np.sin(az), 0.0]))
        p_e_q = np.array([0.0, 0.0, h])
        off = rng.uniform(0.0, 2.0) * h * np.array([np.cos(az), np.sin(az)])  # around the view's edge
        R_e_m = Rotation.from_euler("zx", [rng.uniform(-np.pi, np.pi), rng.normal(0, 0.05)])
        yield R_e_q, p_e_q, R_e_m, np.array([off[0], off[1], rng.uniform(0.0, 0.3)])


def test_pad_in_frame_false_means_a_ground_only_image_and_no_detection():
    sim_a = CameraSim(CAM, "default", np.random.default_rng(3))
    sim_b = CameraSim(CAM, "default", np.random.default_rng(3))  # same draws: pad far away
    camera, ext = load_camera(CAM)
    trk = PadTracker(camera, load_pad_layout("default"), None, ext.R_q_c, ext.p_q_c_m)
    R_q_c = R_q_c_of(sim_a.cam)
    skipped = shown = 0
    for k, (R_e_q, p_e_q, R_e_m, p_e_m) in enumerate(_poses(160)):
        R_e_c, p_e_c = camera_pose(R_e_q, p_e_q, R_q_c, np.asarray(sim_a.cam.t_q_c_m))
        img = sim_a.render(R_e_c, p_e_c, R_e_m, p_e_m, t_s=0.1 * k)
        far = sim_b.render(R_e_c, p_e_c, R_e_m, p_e_m + np.array([5.0e4, 0.0, 0.0]), t_s=0.1 * k)
        if sim_a.pad_in_frame(R_e_c, p_e_c, R_e_m, p_e_m, t_s=0.1 * k):
            shown += 1
            continue
        skipped += 1
        assert np.array_equal(img, far), f"pose {k}: pad pixels in a frame pad_in_frame rejected"
        # and the detector, searched and windowed around where the pad would be, finds nothing
        assert trk.detector.detect(img, None, 2.0, prefilter=True) == []
        assert trk.detector.detect(img, None, 1.0) == []
    assert skipped >= 40 and shown >= 40, (skipped, shown)


def test_pad_in_frame_true_when_the_pad_is_in_the_middle_and_false_in_a_dropout():
    sim = CameraSim(CAM, "default", np.random.default_rng(3), vision_dropouts=[(2.0, 1.0)])
    R_e_c, p_e_c = camera_pose(Rotation.identity(), np.array([0.0, 0.0, 6.0]), R_q_c_of(sim.cam), np.zeros(3))
    assert sim.pad_in_frame(R_e_c, p_e_c, Rotation.identity(), np.zeros(3), t_s=1.0)
    assert not sim.pad_in_frame(R_e_c, p_e_c, Rotation.identity(), np.zeros(3), t_s=2.5)
    # behind the camera / camera under the deck
    assert not sim.pad_in_frame(R_e_c, p_e_c, Rotation.identity(), np.array([0.0, 0.0, 12.0]), t_s=1.0)


@pytest.mark.parametrize("mode", ["black", "no_pad"])
def test_skipped_frames_leave_later_frames_bit_identical(mode):
    kw = dict(vision_dropouts=[(0.25, 0.1)], dropout_mode=mode)
    full = CameraSim(CAM, "default", np.random.default_rng(8), **kw)
    skipping = CameraSim(CAM, "default", np.random.default_rng(8), **kw)
    R_q_c = R_q_c_of(full.cam)
    for k in range(8):
        t = 0.05 * k
        R_e_c, p_e_c = camera_pose(Rotation.from_euler("x", 0.02 * k), np.array([0.3, 0.0, 5.0]), R_q_c, np.zeros(3))
        p_e_m = np.array([40.0, 0.0, 0.0]) if k in (1, 2) else np.zeros(3)  # frames 1, 2: pad out of view
        img = full.render(R_e_c, p_e_c, Rotation.identity(), p_e_m, t_s=t)
        if skipping.pad_in_frame(R_e_c, p_e_c, Rotation.identity(), p_e_m, t_s=t):
            assert np.array_equal(img, skipping.render(R_e_c, p_e_c, Rotation.identity(), p_e_m, t_s=t)), k
        else:
            skipping.skip(t_s=t)
    assert skipping.frames_skipped == 4 and skipping.frames_rendered == 4  # frames 1, 2 and the dropout 5, 6


def _state(trk: PadTracker) -> tuple:
    return (dataclasses.asdict(trk.stats), trk._miss_streak, trk.last_mode, trk.last_window, trk.last_decimate,
            trk.last_pose, trk.last_detections)


@pytest.mark.parametrize("cfg", [TrackerConfig(), TrackerConfig(search_on_window_miss=False, window_max_misses=1000)],
                         ids=["default", "track_only"])
def test_tracker_state_after_a_blank_frame_equals_after_a_padless_image(cfg):
    camera, ext = load_camera(CAM)
    layout = load_pad_layout("default")
    real = PadTracker(camera, layout, cfg, ext.R_q_c, ext.p_q_c_m)
    blank = PadTracker(camera, layout, cfg, ext.R_q_c, ext.p_q_c_m)
    sim = CameraSim(CAM, "default", np.random.default_rng(4))
    R_q_c = R_q_c_of(sim.cam)
    rng = np.random.default_rng(9)
    for k in range(12):
        R_e_q = Rotation.from_euler("z", rng.uniform(-3, 3)) * Rotation.from_rotvec([*rng.normal(0, 0.1, 2), 0])
        p_e_q = np.array([*rng.uniform(-3, 3, 2), rng.uniform(2.0, 15.0)])
        R_e_c, p_e_c = camera_pose(R_e_q, p_e_q, R_q_c, np.asarray(sim.cam.t_q_c_m))
        p_e_m = np.array([300.0, 0.0, 0.0])
        assert not sim.pad_in_frame(R_e_c, p_e_c, Rotation.identity(), p_e_m, t_s=0.05 * k)
        img = sim.render(R_e_c, p_e_c, Rotation.identity(), p_e_m, t_s=0.05 * k)
        # a prediction that the pad is below (windowed track -> misses -> search), or none
        pred = None if k % 5 == 4 else np.array([*rng.normal(0, 0.5, 2), -p_e_q[2]])
        a = real.process(Frame(k, 0.05 * k, img), R_e_q, pred)
        b = blank.process(Frame(k, 0.05 * k, BlankImage(img.shape)), R_e_q, pred)
        assert isinstance(a, FrameMiss) and a == b
        assert _state(real) == _state(blank), k
    assert real.stats.misses == 12 and real.stats.search_frames >= 2
    # default: 2 windowed misses, then full-frame search; track_only: every predicted frame windowed
    assert real.stats.track_frames == (2 if cfg.search_on_window_miss else 10)


def test_blank_image_of_the_wrong_shape_is_a_bad_frame():
    camera, ext = load_camera(CAM)
    trk = PadTracker(camera, load_pad_layout("default"), None, ext.R_q_c, ext.p_q_c_m)
    out = trk.process(Frame(1, 0.0, BlankImage((10, 10))), Rotation.identity(), None)
    assert isinstance(out, FrameMiss) and trk.stats.dropped_bad_frame == 1 and trk.stats.search_frames == 0


def test_rendered_landing_is_the_same_with_and_without_the_shortcut(monkeypatch):
    """The thesis approach: the pad enters the view near 20 s; 22 s of flight covers both kinds of frame."""
    from harness.fly import fly
    from guidance.params import load_lander_config

    skips = []
    real_skip = CameraSim.skip
    monkeypatch.setattr(CameraSim, "skip", lambda self, *, t_s: (skips.append(t_s), real_skip(self, t_s=t_s))[1])
    cfg = load_lander_config("lander_tuned")
    runs = {}
    for rp in (True, False):
        r = fly("thesis", 1, vision="rendered", lander_cfg=cfg, max_sim_s=22.0, render_padless_frames=rp)
        d = r.to_dict()
        d.pop("wall_time_s")
        runs[rp] = d
        assert (len(skips) > 0) == (not rp)
    assert runs[False] == runs[True]
    assert runs[True]["detections"] > 0 and len(skips) > 100
