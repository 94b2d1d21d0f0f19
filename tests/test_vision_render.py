"""The sitl camera renderer: determinism, dropouts, exposure, blur, no false pads, configs."""

import dataclasses

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from config.loader import ConfigError
from sitl.camera import CameraMotion, CameraSim, load_camera_config, load_pad_config
from vision import DetectorConfig, PadTracker, TagDetector, load_camera, load_pad_layout
from vision.tracker import Frame

DOWN = Rotation.identity()


def _sim(seed=1, cam="ueye752", pad="default", **kw):
    return CameraSim(cam, pad, np.random.default_rng(seed), **kw)


def test_shape_dtype_and_seeded_determinism():
    a = _sim(5).render_from_body(DOWN, np.array([0.2, 0.1, 3.0]), DOWN, np.zeros(3), t_s=0.0)
    b = _sim(5).render_from_body(DOWN, np.array([0.2, 0.1, 3.0]), DOWN, np.zeros(3), t_s=0.0)
    c = _sim(6).render_from_body(DOWN, np.array([0.2, 0.1, 3.0]), DOWN, np.zeros(3), t_s=0.0)
    assert a.shape == (480, 752) and a.dtype == np.uint8
    assert np.array_equal(a, b) and not np.array_equal(a, c)


@pytest.mark.parametrize("cam", ["thesis65", "ueye752", "fisheye752", "hd1280"])
def test_every_camera_renders_the_pad_where_it_should(cam):
    sim = _sim(cam=cam)
    img = sim.render_from_body(DOWN, np.array([0.0, 0.0, 2.0]), DOWN, np.zeros(3), t_s=0.0)
    cfg = load_camera_config(cam)
    assert img.shape == (cfg.height_px, cfg.width_px)
    camera, ext = load_camera(cam)
    trk = PadTracker(camera, load_pad_layout("default"), None, ext.R_q_c, ext.p_q_c_m)
    obs = trk.process(Frame(0, 0.0, img), DOWN, None)
    assert hasattr(obs, "p_rel_q0_m") and np.allclose(obs.p_rel_q0_m, [0, 0, -2.0], atol=0.03)


def test_vision_dropouts_black_or_no_pad():
    pose = (DOWN, np.array([0.0, 0.0, 2.0]), DOWN, np.zeros(3))
    sim = _sim(vision_dropouts=[(1.0, 0.5)])
    assert sim.in_dropout(1.2) and not sim.in_dropout(1.6)
    dark = sim.render_from_body(*pose, t_s=1.2)
    assert dark.mean() < 15  # black out: noise around the black level only
    sim2 = _sim(vision_dropouts=[(1.0, 0.5)], dropout_mode="no_pad")
    det = TagDetector(DetectorConfig())
    assert det.detect(sim2.render_from_body(*pose, t_s=1.2), None, 1.0) == []
    assert len(det.detect(sim2.render_from_body(*pose, t_s=1.6), None, 1.0)) >= 2


def test_exposure_gain_and_noise():
    cfg = load_camera_config("ueye752")
    bright = dataclasses.replace(cfg, sensor=dataclasses.replace(cfg.sensor, gain=1.0, gain_jitter=0.0))
    dim = dataclasses.replace(cfg, sensor=dataclasses.replace(cfg.sensor, gain=0.3, gain_jitter=0.0))
    pose = (DOWN, np.array([0.0, 0.0, 6.0]), DOWN, np.zeros(3))
    a = CameraSim(bright, "default", np.random.default_rng(1)).render_from_body(*pose, t_s=0.0).astype(float)
    b = CameraSim(dim, "default", np.random.default_rng(1)).render_from_body(*pose, t_s=0.0).astype(float)
    assert b.mean() < 0.45 * a.mean()
    quiet = dataclasses.replace(cfg, sensor=dataclasses.replace(cfg.sensor, noise_std_dn=0.0, gain_jitter=0.0))
    noisy = dataclasses.replace(cfg, sensor=dataclasses.replace(cfg.sensor, noise_std_dn=6.0, gain_jitter=0.0))
    q = CameraSim(quiet, "default", np.random.default_rng(1)).render_from_body(*pose, t_s=0.0).astype(float)
    n = CameraSim(noisy, "default", np.random.default_rng(1)).render_from_body(*pose, t_s=0.0).astype(float)
    assert 4.5 < np.std(n - q) < 7.0


def test_motion_blur_follows_body_rates():
    cfg = load_camera_config("ueye752")
    long = dataclasses.replace(cfg, sensor=dataclasses.replace(cfg.sensor, exposure_s=0.02, noise_std_dn=0.0, gain_jitter=0.0))
    sim = CameraSim(long, "default", np.random.default_rng(1))
    R_q_c = Rotation.from_matrix(long.R_q_c_matrix)
    pose = (DOWN, np.array([0.0, 0.0, 3.0]), DOWN, np.zeros(3))
    sharp = sim.render_from_body(*pose, t_s=0.0).astype(float)
    still = CameraMotion.from_body(DOWN, np.zeros(3), np.zeros(3), R_q_c)
    assert np.array_equal(sim.render_from_body(*pose, t_s=0.0, motion=still).astype(float), sharp)
    roll = CameraMotion.from_body(DOWN, np.array([2.0, 0.0, 0.0]), np.zeros(3), R_q_c)  # 2 rad/s roll
    blurred = sim.render_from_body(*pose, t_s=0.0, motion=roll).astype(float)
    gx = lambda im: np.abs(np.diff(im, axis=1)).mean()
    gy = lambda im: np.abs(np.diff(im, axis=0)).mean()
    # roll about body x moves the image along camera x (= -y_body): horizontal gradients get smeared
    assert gx(blurred) < 0.7 * gx(sharp) and gy(blurred) > 0.8 * gy(sharp)


def test_no_false_pad_in_frames_without_pad():
    sim = _sim(21)
    camera, ext = load_camera("ueye752")
    trk = PadTracker(camera, load_pad_layout("default"), None, ext.R_q_c, ext.p_q_c_m)
    rng = np.random.default_rng(0)
    far = np.array([1e4, 1e4, 0.0])  # the pad is kilometres away
    for k in range(40):
        R = Rotation.from_euler("z", rng.uniform(-3, 3)) * Rotation.from_rotvec([*rng.normal(0, 0.2, 2), 0])
        p = np.array([*rng.uniform(-200, 200, 2), rng.uniform(1, 25)])
        out = trk.process(Frame(k, 0.0, sim.render_from_body(R, p, DOWN, far, t_s=0.0)), R, None)
        assert not hasattr(out, "p_rel_q0_m")
    assert trk.stats.observations == 0 and trk.stats.errors == 0


def test_delay_sampling_and_config_errors(tmp_path):
    sim = _sim(delay_s=0.05, delay_jitter_s=0.005)
    d = np.array([sim.sample_delay_s() for _ in range(2000)])
    assert abs(d.mean() - 0.05) < 0.001 and abs(d.std() - 0.005) < 0.001 and d.min() >= 0
    bad = tmp_path / "pad.yaml"
    bad.write_text("tags:\n  - {id: 0, size_m: 0.5, x_m: 0.0, y_m: 0.0}\ndeck_m: [-0.1, 0.1, -0.1, 0.1]\n")
    with pytest.raises(ConfigError, match="does not fit"):
        load_pad_config(bad)
    bad.write_text("model: pinhole\nwidth_px: 0\n")
    with pytest.raises(ConfigError, match="width_px"):
        load_camera_config(bad)
    for name in ("default", "single020", "single030"):
        assert load_pad_config(name).tags
    assert load_pad_config("single020").tags[0].size_m == pytest.approx(0.20)


def test_from_scenario_reads_camera_pad_delay_and_dropouts():
    from types import SimpleNamespace

    sc = SimpleNamespace(camera="thesis65", pad="single020", camera_delay_s=0.07, camera_delay_jitter_s=0.0,
                         camera_rate_hz=15.0, vision_dropouts=((2.0, 1.0),))
    sim = CameraSim.from_scenario(sc, np.random.default_rng(0))
    assert sim.cam.name == "thesis65" and sim.pad.name == "single020" and sim.rate_hz == 15.0
    assert sim.sample_delay_s() == pytest.approx(0.07) and sim.in_dropout(2.5) and not sim.in_dropout(3.1)
    try:
        from sitl.scenario import Scenario  # the real one, when the world engineer's module is present
    except ImportError:
        return
    sim = CameraSim.from_scenario(Scenario(), np.random.default_rng(0))
    assert sim.shape[0] > 0
