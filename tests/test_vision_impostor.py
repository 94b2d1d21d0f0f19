"""Sightings of our tag ids that are not the pad (issue 13's "impossible size or pose" fault):
rejected, counted, never turned into a measurement.

- An impostor pad printed with the layout's ids at other sizes (config/pads/impostor.yaml, drawn
  by sitl beside the real pad): every id is seen twice; the pose must be the real pad's.
- A pad pose tilted far from level (a poster on a wall, a board held up): rejected.
- One id seen twice with nothing else to tell them apart: no pose, not a guess.
"""

import dataclasses

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sitl.camera.config import load_pad_config, with_decoy
from sitl.camera.render import CameraSim
from sitl.scenario import load_scenario
from sitl.world import World
from vision.detector import TagDetection, TagDetector
from vision.pad_layout import tag_corners_m
from vision.pose import solve_pad_pose
from vision.tracker import Frame, PadTracker

from estimation.measurements import FrameMiss, PadObservation


def _frame(scenario_name: str, seed: int = 1, t_s: float = 0.0):
    sc = load_scenario(scenario_name)
    w = World(sc, seed)
    cam = CameraSim.from_scenario(sc, np.random.default_rng(seed))
    R_q_c = Rotation.from_matrix(cam.cam.R_q_c_matrix)
    R_e_c, p_e_c = w.camera_pose(R_q_c, np.asarray(cam.cam.t_q_c_m, float), t_s)
    R_e_m, p_e_m = w.pad_pose(t_s)
    R_e_q, _ = w.vehicle_pose(t_s)
    return sc, cam.render(R_e_c, p_e_c, R_e_m, p_e_m, t_s=t_s), R_e_q


def _observe(scenario_name: str):
    sc, img, R_e_q = _frame(scenario_name)
    tracker = PadTracker.from_names(sc.camera, "default")  # the companion's layout: ids 0, 1, 2
    return tracker, tracker.process(Frame(1, 0.0, img), R_e_q)


def test_an_impostor_with_our_ids_is_drawn_and_every_id_is_seen_twice():
    _, img, _ = _frame("e2e_arc_impostor")
    ids = sorted(d.tag_id for d in TagDetector().detect(img, decimate=1.0))
    assert len(ids) >= 4 and all(ids.count(i) == 2 for i in set(ids)), ids


def test_the_pose_is_the_real_pads_and_the_impostors_sightings_are_counted():
    _, plain = _observe("e2e_arc")
    tracker, obs = _observe("e2e_arc_impostor")
    assert isinstance(plain, PadObservation) and isinstance(obs, PadObservation), obs
    # the same pad as without the impostor (the impostor is 2.5 m away; a wrong pick would be metres off,
    # a 3x-wrong size a range error of metres)
    assert np.linalg.norm(obs.p_rel_q0_m - plain.p_rel_q0_m) < 0.02, (obs.p_rel_q0_m, plain.p_rel_q0_m)
    assert tracker.stats.rejected_tags == 2  # ids 0 and 2, one sighting each
    assert tracker.stats.rejected == 2


def _level_pose(tracker: PadTracker):
    _, img, R_e_q = _frame("e2e_arc")
    assert isinstance(tracker.process(Frame(1, 0.0, img), R_e_q), PadObservation)
    return tracker.last_pose, R_e_q


def _detections_of(tracker: PadTracker, R_c_m: np.ndarray, t_c_m: np.ndarray, ids=(0, 1, 2)) -> list[TagDetection]:
    out = []
    for i in ids:
        px = tracker.camera.project(tag_corners_m(tracker.layout.tag(i)) @ R_c_m.T + t_c_m)
        out.append(TagDetection(i, px, 0, 100.0))
    return out


@pytest.mark.parametrize("tilt_deg, accepted", [(15.0, True), (50.0, False)])
def test_a_pad_pose_tilted_far_from_level_is_rejected_and_counted(monkeypatch, tilt_deg, accepted):
    tracker = PadTracker.from_names("thesis65", "default")
    level, R_e_q = _level_pose(tracker)
    # the same pad, turned about its own x axis (a board held up, a poster on a slope)
    R_tilted = level.R_c_m @ Rotation.from_euler("x", tilt_deg, degrees=True).as_matrix()
    dets = _detections_of(tracker, R_tilted, level.t_c_m_m, ids=(0, 2))
    monkeypatch.setattr(tracker.detector, "detect", lambda *a, **k: list(dets))
    before = tracker.stats.rejected_tilted
    out = tracker.process(Frame(2, 0.1, np.zeros((tracker.camera.height_px, tracker.camera.width_px), np.uint8)),
                          R_e_q)
    assert isinstance(out, PadObservation) is accepted, out
    assert tracker.stats.rejected_tilted - before == (0 if accepted else 1)


def test_one_id_seen_twice_with_nothing_else_to_ask_gives_no_pose():
    tracker = PadTracker.from_names("thesis65", "default")
    level, R_e_q = _level_pose(tracker)
    a = _detections_of(tracker, level.R_c_m, level.t_c_m_m, ids=(0,))
    b = _detections_of(tracker, level.R_c_m, level.t_c_m_m + np.array([1.5, 0.0, 0.0]), ids=(0,))
    assert solve_pad_pose(tracker.camera, tracker.layout, a) is not None  # either alone is a good pose
    assert solve_pad_pose(tracker.camera, tracker.layout, a + b) is None
    monkeypatch_dets = a + b
    tracker.detector.detect = lambda *a_, **k: list(monkeypatch_dets)  # type: ignore[method-assign]
    out = tracker.process(Frame(2, 0.1, np.zeros((tracker.camera.height_px, tracker.camera.width_px), np.uint8)),
                          R_e_q)
    assert isinstance(out, FrameMiss)
    assert tracker.stats.rejected_ambiguous >= 1


def test_a_copy_with_the_other_tags_to_ask_is_told_apart():
    """Id 0 seen twice, ids 1 and 2 once: the sighting of 0 where the layout puts it is kept."""
    tracker = PadTracker.from_names("thesis65", "default")
    level, _ = _level_pose(tracker)
    real = _detections_of(tracker, level.R_c_m, level.t_c_m_m)
    copy = _detections_of(tracker, level.R_c_m, level.t_c_m_m + np.array([1.5, 0.0, 0.0]), ids=(0,))
    for order in (real + copy, copy + real):  # whichever the detector lists first
        pose = solve_pad_pose(tracker.camera, tracker.layout, order)
        assert pose is not None and pose.n_tags == 3 and pose.rejected_tags == 1
        assert np.linalg.norm(pose.t_c_m_m - level.t_c_m_m) < 0.01


def test_an_impostor_must_repeat_an_id_and_a_decoy_must_not():
    with pytest.raises(ValueError, match="repeats none"):
        with_decoy(load_pad_config("default"), load_pad_config("decoy"), (0.0, 2.5), same_ids=True)
    with pytest.raises(ValueError, match="repeats tag ids"):
        with_decoy(load_pad_config("default"), load_pad_config("impostor"), (0.0, 2.5))
    both = with_decoy(load_pad_config("default"), load_pad_config("impostor"), (0.0, 2.5), same_ids=True)
    assert sorted(t.id for t in both.tags) == [0, 0, 1, 1, 2, 2]
    with pytest.raises(ValueError, match="duplicate tag ids"):
        dataclasses.replace(both, allow_duplicate_ids=False)
