"""PadTracker on rendered frames: (2.26) measurement, search vs track, bad input never raises."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from estimation.measurements import FrameMiss, PadObservation
from sitl.camera import CameraSim
from sitl.camera.geometry import true_p_rel_q0, true_R_q0_m
from vision import Frame, PadTracker, TrackerConfig, WindowConfig, load_camera, load_pad_layout


@pytest.fixture(scope="module")
def setup():
    camera, ext = load_camera("ueye752")
    layout = load_pad_layout("default")
    sim = CameraSim("ueye752", "default", np.random.default_rng(11))
    return camera, ext, layout, sim


def _tracker(setup, **kw):
    camera, ext, layout, _ = setup
    return PadTracker(camera, layout, None, ext.R_q_c, ext.p_q_c_m)


def test_attitude_compensated_measurement(setup):
    camera, ext, layout, sim = setup
    trk = _tracker(setup)
    R_e_q = Rotation.from_euler("z", 120, degrees=True) * Rotation.from_euler("xy", [15, -10], degrees=True)
    p_e_q = np.array([3.0, -2.0, 6.0])
    R_e_m = Rotation.from_euler("z", -30, degrees=True)
    p_e_m = np.array([4.0, -1.2, 0.0])
    img = sim.render_from_body(R_e_q, p_e_q, R_e_m, p_e_m, t_s=12.5)
    obs = trk.process(Frame(7, 12.5, img), R_e_q, None)
    assert isinstance(obs, PadObservation) and obs.frame_id == 7 and obs.t_capture_s == 12.5
    truth = true_p_rel_q0(R_e_q, p_e_q, p_e_m)
    h = p_e_q[2]
    assert np.hypot(*(obs.p_rel_q0_m - truth)[:2]) < 0.01 * h
    assert abs(obs.p_rel_q0_m[2] - truth[2]) < 0.02 * h
    assert (obs.R_q0_m.inv() * true_R_q0_m(R_e_q, R_e_m)).magnitude() < np.radians(2.0)
    assert obs.cov_q0_m2.shape == (3, 3) and np.all(np.linalg.eigvalsh(obs.cov_q0_m2) > 0)
    # the wrong attitude (5 deg roll off, as if 'latest' instead of at capture) moves P_r by ~h tan 5deg
    wrong = trk.process(Frame(8, 12.5, img), R_e_q * Rotation.from_euler("x", 5, degrees=True), None)
    assert np.hypot(*(wrong.p_rel_q0_m - truth)[:2]) > 0.05 * h
    assert trk.stats.errors == 0


def test_track_window_finds_small_far_tag_search_misses():
    """Issue 4: full-frame search at decimation 2 misses small tags; the window at decimation 1
    recovers them (a 0.30 m tag at 12 m is ~11 px with ueye752)."""
    camera, ext = load_camera("ueye752")
    layout = load_pad_layout("single030")
    sim = CameraSim("ueye752", "single030", np.random.default_rng(11))
    rng = np.random.default_rng(3)
    found = {"search": 0, "track": 0}
    cfg = TrackerConfig(search_on_window_miss=False)
    for k in range(8):
        R_e_q = Rotation.from_euler("z", rng.uniform(-3, 3)) * Rotation.from_rotvec([*rng.normal(0, 0.08, 2), 0])
        p_e_q = np.array([*rng.uniform(-1, 1, 2), 12.0])
        img = sim.render_from_body(R_e_q, p_e_q, Rotation.identity(), np.zeros(3), t_s=0.0)
        truth = true_p_rel_q0(R_e_q, p_e_q, np.zeros(3))
        s = PadTracker(camera, layout, cfg, ext.R_q_c, ext.p_q_c_m)
        found["search"] += isinstance(s.process(Frame(k, 0.0, img), R_e_q, None), PadObservation)
        assert s.last_mode == "search" and s.last_decimate == 2.0
        t = PadTracker(camera, layout, cfg, ext.R_q_c, ext.p_q_c_m)
        pred = truth + rng.normal(0, 0.15, 3)  # a relative-estimator prediction ~ a dm off
        found["track"] += isinstance(t.process(Frame(k, 0.0, img), R_e_q, pred), PadObservation)
        assert t.last_mode == "track" and t.last_window is not None and t.last_decimate == 1.0
    assert found["track"] >= 7 and found["search"] <= 2, found


def test_wrong_prediction_falls_back_to_search(setup):
    camera, ext, layout, sim = setup
    R_e_q = Rotation.identity()
    p_e_q = np.array([0.0, 0.0, 4.0])
    img = sim.render_from_body(R_e_q, p_e_q, Rotation.identity(), np.array([1.0, 0.5, 0.0]), t_s=0.0)
    trk = _tracker(setup)
    obs = trk.process(Frame(0, 0.0, img), R_e_q, np.array([-1.2, -0.8, -4.0]))  # window far from the pad
    assert isinstance(obs, PadObservation) and trk.last_mode == "search"
    assert trk.stats.track_frames == 1 and trk.stats.search_frames == 1


def test_bad_input_dropped_and_counted_never_raises(setup):
    camera, ext, layout, sim = setup
    trk = _tracker(setup)
    good = np.zeros((480, 752), np.uint8)
    R = Rotation.identity()
    cases = [
        Frame(1, 1.0, np.zeros((480, 640), np.uint8)),  # wrong size
        Frame(2, 1.0, good.astype(np.float32)),  # wrong dtype
        Frame(3, 1.0, np.zeros((480, 752, 3), np.uint8)),  # colour
        Frame(4, 1.0, None),  # no image at all
        "not a frame",
    ]
    for c in cases:
        out = trk.process(c, R, None)  # type: ignore[arg-type]
        assert isinstance(out, FrameMiss)
    assert trk.stats.dropped_bad_frame == 5
    assert isinstance(trk.process(Frame(5, 1.0, good), None, None), FrameMiss)  # no attitude at capture
    assert trk.stats.dropped_no_attitude == 1
    assert isinstance(trk.process(Frame(6, float("nan"), good), R, None), FrameMiss)
    assert trk.stats.dropped_bad_time == 1
    out = trk.process(Frame(7, 1.0, good), R, np.array([np.nan, 0, -3]))  # NaN prediction -> search
    assert isinstance(out, FrameMiss) and out.frame_id == 7 and trk.stats.misses == 1
    assert trk.stats.errors == 0


def test_window_plan_follows_range(setup):
    """Far: a small window around the big tag at full resolution; mid: the window holds the big tag;
    near touchdown: the big tag cannot be wholly in view, the small ones are big: decimate, pre-blur."""
    camera, ext, layout, sim = setup
    trk = _tracker(setup)
    far_size, far_dec, far_blur = trk._plan(np.array([0.0, 0.0, 20.0]))
    assert far_size[0] < 200 and far_dec == 1.0 and not far_blur  # big tag ~19 px
    mid_size, _, _ = trk._plan(np.array([0.0, 0.0, 8.0]))
    big_reach_px = (0.65 + 0.71 * 0.90) * camera.fx_px / 8.0
    assert big_reach_px < mid_size[0] / 2 < 2 * big_reach_px
    _, close_dec, close_blur = trk._plan(np.array([0.0, 0.0, 0.4]))
    assert close_dec > 1.0 and close_blur


def test_read_only_frames_from_the_socket_are_processed(setup):
    """SitlSocketSource hands out read-only views of the received bytes."""
    camera, ext, layout, sim = setup
    img = sim.render_from_body(Rotation.identity(), np.array([0.0, 0.0, 5.0]), Rotation.identity(), np.zeros(3), t_s=0.0)
    ro = np.frombuffer(img.tobytes(), np.uint8).reshape(img.shape)
    assert not ro.flags.writeable
    trk = _tracker(setup)
    assert isinstance(trk.process(Frame(0, 0.0, ro), Rotation.identity(), None), PadObservation)
    assert isinstance(trk.process(Frame(1, 0.0, ro), Rotation.identity(), np.array([0.0, 0.0, -5.0])), PadObservation)
    assert trk.stats.errors == 0


def _pad_near_edge(setup, u_px: float, v_px: float, h_m: float):
    """A level vehicle h_m above the ground, the pad placed so its centre images at (u_px, v_px)."""
    camera, ext, layout, sim = setup
    R_e_q = Rotation.identity()
    p_e_q = np.array([0.0, 0.0, h_m])
    ray = camera.undistort_points(np.array([[u_px, v_px]]))[0]
    R_e_c = R_e_q * (ext.R_q_c if isinstance(ext.R_q_c, Rotation) else Rotation.from_matrix(ext.R_q_c))
    p_e_c = p_e_q + R_e_q.apply(ext.p_q_c_m)
    d_e = R_e_c.apply([ray[0], ray[1], 1.0])
    p_e_m = p_e_c + d_e * (-p_e_c[2] / d_e[2])  # where that pixel's ray meets the ground
    p_e_m[2] = 0.0
    img = sim.render_from_body(R_e_q, p_e_q, Rotation.identity(), p_e_m, t_s=0.0)
    return img, R_e_q, true_p_rel_q0(R_e_q, p_e_q, p_e_m)


@pytest.mark.parametrize("uv", [(45.0, 240.0), (707.0, 240.0), (376.0, 40.0), (376.0, 440.0)])
def test_pad_near_the_image_edge_is_found_in_a_full_size_window(setup, uv):
    """Issue 13: a window crossing the image border keeps its size, moved inside the image; the
    tag is found in it, with no whole-frame search (the thesis's clamp below 85 % (4.2.2) sent
    these frames to the whole frame, the detector's p99).  The same frames with the thesis rule
    do fall back: the check can tell the two apart."""
    camera, ext, layout, sim = setup
    img, R_e_q, truth = _pad_near_edge(setup, *uv, h_m=5.0)
    pred = truth + np.array([0.04, -0.03, 0.05])  # a prediction a few cm off
    trk = _tracker(setup)
    obs = trk.process(Frame(0, 0.0, img), R_e_q, pred)
    assert isinstance(obs, PadObservation), uv
    assert trk.last_mode == "track" and trk.stats.search_frames == 0 and trk.stats.window_fallbacks == 0
    w = trk.last_window
    assert 0 <= w.x0 and w.x1 <= camera.width_px and 0 <= w.y0 and w.y1 <= camera.height_px
    assert w.x0 == 0 or w.x1 == camera.width_px or w.y0 == 0 or w.y1 == camera.height_px  # it met the border
    from vision.compensation import predicted_in_camera

    size, _, _ = trk._plan(predicted_in_camera(R_e_q.as_matrix(), trk.R_q_c, trk.p_q_c_m, pred))
    cap_w, cap_h = trk.cfg.window.width_px, trk.cfg.window.height_px
    want_w, want_h = (min(cap_w, size[0]), min(cap_h, size[1])) if size else (cap_w, cap_h)
    assert w.x1 - w.x0 >= want_w - 1 and w.y1 - w.y0 >= want_h - 1  # not shrunk by the border
    assert np.hypot(*(obs.p_rel_q0_m - truth)[:2]) < 0.02 * 5.0
    for d in trk.last_detections:  # what was found lies in the region searched
        assert np.all(d.corners_px >= [w.x0, w.y0]) and np.all(d.corners_px < [w.x1, w.y1])

    thesis = PadTracker(camera, layout, TrackerConfig(window=WindowConfig(shift_inside=False)), ext.R_q_c, ext.p_q_c_m)
    thesis.process(Frame(0, 0.0, img), R_e_q, pred)
    assert thesis.stats.window_fallbacks == 1 and thesis.last_mode == "search"
