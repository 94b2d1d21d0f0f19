"""sitl's decoy pad (scenario keys decoy_pad, decoy_offset_m): drawn beside the real pad by the
real-time camera, with tag ids the companion's layout lacks; without the keys nothing changes."""

import dataclasses

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sitl.camera.config import load_pad_config, with_decoy
from sitl.camera.render import CameraSim
from sitl.scenario import load_scenario
from sitl.world import World
from vision.detector import TagDetector


def _frame(scenario, seed=1):
    w = World(scenario, seed)
    cam = CameraSim.from_scenario(scenario, np.random.default_rng(seed))
    R_q_c = Rotation.from_matrix(cam.cam.R_q_c_matrix)
    R_e_c, p_e_c = w.camera_pose(R_q_c, np.asarray(cam.cam.t_q_c_m, float), 0.0)
    R_e_m, p_e_m = w.pad_pose(0.0)
    return cam, cam.render(R_e_c, p_e_c, R_e_m, p_e_m, t_s=0.0)


def test_the_decoy_is_drawn_beside_the_real_pad_with_its_own_ids():
    sc = load_scenario("e2e_arc_decoy")
    cam, img = _frame(sc)
    ids = sorted(d.tag_id for d in TagDetector().detect(img, decimate=1.0))
    assert {10, 11, 12} & set(ids) and {0, 1, 2} & set(ids), ids  # both pads in view from the start
    real_ids = {t.id for t in load_pad_config("default").tags}
    assert not {10, 11, 12} & real_ids  # the companion's layout (default) has none of the decoy's


def test_without_the_decoy_keys_the_frame_is_bit_identical():
    sc = load_scenario("e2e_arc_decoy")
    plain = dataclasses.replace(sc, decoy_pad=None)
    base = load_scenario("e2e_arc")
    _, a = _frame(plain)
    _, b = _frame(dataclasses.replace(base, name=plain.name, description=plain.description))
    assert np.array_equal(a, b)
    _, c = _frame(sc)
    assert not np.array_equal(a, c)


def test_a_decoy_repeating_a_real_tag_id_is_refused_by_name():
    with pytest.raises(ValueError, match="repeats tag ids"):
        with_decoy(load_pad_config("default"), load_pad_config("default"), (0.0, 2.5))
