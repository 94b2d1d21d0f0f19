"""CameraSim's undistorted-pinhole fast path (plane homographies + cv2.warpPerspective) against the
ray-map path it replaces and against an exact per-pixel reference.

Tolerances (DN = grey levels of the 8-bit image; reflectance 1 = 255 DN):
- ground, fast path vs exact per-pixel float64 map: <= 1 DN (fixed-point bilinear weights);
- pad deck, fast path vs the per-pixel ray-map path: <= 0.5 DN (measured <= 0.1 DN);
- the ray-map ground (8-px grid, upsampled) is itself only approximate: the fast path is compared
  with it on average (mean |difference| <= 1 DN away from the 4-px image border, where the coarse
  grid's clamped extrapolation is off by up to a few texels).
"""

import math

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sitl.camera import CameraSim
from sitl.camera.render import _plane_homography
from vision import PadTracker, load_camera, load_pad_layout
from vision.tracker import Frame

NADIR = Rotation.from_euler("x", 180, degrees=True)  # camera z (optical axis) along -z_E


def _pair(cam="thesis65", seed=3):
    fast = CameraSim(cam, "default", np.random.default_rng(seed), ground_variants=2)
    slow = CameraSim(cam, "default", np.random.default_rng(seed), ground_variants=2, homographies=False)
    return fast, slow


def _random_poses(n, seed=0):
    """Camera / pad poses near a landing: 0.3-25 m up, tilted up to 35 deg, any yaw; the pad tilted
    up to 5 deg (a ship deck) and somewhere below the camera."""
    rng = np.random.default_rng(seed)
    for _ in range(n):
        axis = rng.normal(size=2)
        tilt = Rotation.from_rotvec(np.radians(rng.uniform(0, 35)) * np.array([*axis / np.hypot(*axis), 0.0]))
        Rec = (Rotation.from_euler("z", rng.uniform(0, 360), degrees=True) * tilt * NADIR).as_matrix()
        z = 10 ** rng.uniform(math.log10(0.3), math.log10(25.0))
        pm = np.array([*rng.uniform(-50, 50, 2), rng.uniform(0, 1.0)])
        p = pm + np.array([*rng.uniform(-0.4, 0.4, 2) * (z + 1.0), z])
        Rem = Rotation.from_rotvec(np.radians(rng.uniform(-5, 5, 3)) * np.array([1, 1, 0])).as_matrix()
        yield Rec, p, Rem, pm


def _ground_matrix(sim, Rec, p):
    """Camera ray -> homogeneous ground texture coordinates (as CameraSim._render_ground builds it)."""
    res, T = sim.cam.sensor.ground_texel_m, sim._tile_m
    ox = math.floor((p[0] - T / 2.0) / T) * T
    oy = math.ceil((p[1] + T / 2.0) / T) * T
    A = np.array([[-p[2] / res, 0.0, (p[0] - ox) / res - 0.5], [0.0, p[2] / res, (oy - p[1]) / res - 0.5], [0, 0, 1.0]])
    return A @ Rec


def _exact_ground(sim, Rec, p):
    """The ground through a per-pixel float64 ray-plane intersection (the reference)."""
    h = sim._rays.astype(np.float64) @ _ground_matrix(sim, Rec, p).T
    mx, my = (h[..., 0] / h[..., 2]).astype(np.float32), (h[..., 1] / h[..., 2]).astype(np.float32)
    return cv2.remap(sim._ground, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                     borderValue=float(sim.cam.sensor.sky_dn)).astype(np.float32)


def test_fast_path_applies_only_to_undistorted_pinhole_cameras():
    assert CameraSim("thesis65", "default", np.random.default_rng(0))._k_inv is not None
    assert CameraSim("thesis65", "default", np.random.default_rng(0), homographies=False)._k_inv is None
    for cam in ("ueye752", "fisheye752", "hd1280"):  # distorted: the ray maps stay the only path
        assert CameraSim(cam, "default", np.random.default_rng(0))._k_inv is None


def test_fast_ground_is_the_exact_ray_plane_intersection():
    fast, slow = _pair()
    means = []
    for Rec, p, _, _ in _random_poses(60):
        # the fast path is taken for these near-nadir views (all rays hit the ground, inside the tile)
        assert _plane_homography(_ground_matrix(fast, Rec, p), fast._k_inv, 0, 480, 0, 480,
                                 inside=fast._ground.shape) is not None
        g = fast._render_ground(Rec, p)
        assert np.abs(g - _exact_ground(fast, Rec, p)).max() <= 1.0
        means.append(np.abs(g - slow._render_ground(Rec, p))[4:-4, 4:-4].mean())
    assert max(means) <= 1.0


def test_fast_pad_matches_the_per_pixel_map_path():
    fast, slow = _pair()
    drawn = 0
    for Rec, p, Rem, pm in _random_poses(80, seed=1):
        box = fast._pad_roi(Rec, p, Rem, pm)
        assert (box is None) == (slow._pad_roi(Rec, p, Rem, pm) is None)
        if box is None:
            continue
        base = np.full(fast.shape, 77.0, np.float32)
        a, b = base.copy(), base.copy()
        da = fast._render_pad(a, box, Rec, p, Rem, pm)
        db = slow._render_pad(b, box, Rec, p, Rem, pm)
        assert da == db
        assert np.abs(a - b).max() <= 0.5
        # the same pixels are deck (drawn) in both
        assert np.array_equal(a != 77.0, b != 77.0) or np.mean((a != 77.0) != (b != 77.0)) < 1e-4
        drawn += int(np.any(a != 77.0))
    assert drawn >= 40


def test_rendered_frames_and_their_pad_poses_agree_with_the_map_path():
    fast, slow = _pair(seed=5)
    camera, ext = load_camera("thesis65")
    layout = load_pad_layout("default")
    trk_f = PadTracker(camera, layout, None, ext.R_q_c, ext.p_q_c_m)
    trk_s = PadTracker(camera, layout, None, ext.R_q_c, ext.p_q_c_m)
    seen = 0
    for k, z in enumerate((0.5, 1.0, 2.0, 4.0, 8.0)):
        R_e_q = Rotation.from_euler("xyz", [0.05 * k, -0.04, 0.3 * k])
        args = (R_e_q, np.array([0.1 * k, -0.05, z]), Rotation.identity(), np.zeros(3))
        a = fast.render_from_body(*args, t_s=0.0)
        b = slow.render_from_body(*args, t_s=0.0)
        d = np.abs(a.astype(int) - b.astype(int))
        assert np.mean(d[4:-4, 4:-4]) <= 1.0  # only the approximate ray-map ground differs
        oa = trk_f.process(Frame(k, 0.0, a), R_e_q, None)
        ob = trk_s.process(Frame(k, 0.0, b), R_e_q, None)
        assert hasattr(oa, "p_rel_q0_m") == hasattr(ob, "p_rel_q0_m")
        if hasattr(oa, "p_rel_q0_m"):
            seen += 1
            assert np.allclose(oa.p_rel_q0_m, ob.p_rel_q0_m, atol=2e-3 * max(z, 1.0))
    assert seen >= 4


def test_horizon_in_view_falls_back_to_the_ray_maps():
    fast, slow = _pair()
    # 75 deg off nadir, 32.5 deg half field of view: the top of the image sees the sky
    Rec = (Rotation.from_euler("x", 75, degrees=True) * NADIR).as_matrix()
    p = np.array([0.0, 0.0, 3.0])
    assert _plane_homography(_ground_matrix(fast, Rec, p), fast._k_inv, 0, 480, 0, 480) is None
    a = fast.render(Rec, p, np.eye(3), np.array([0.0, 5.0, 0.0]), t_s=0.0)
    b = slow.render(Rec, p, np.eye(3), np.array([0.0, 5.0, 0.0]), t_s=0.0)
    assert np.array_equal(a, b)  # the very same code path
    assert (a[:20] > 150).mean() > 0.9  # sky (180 DN) above the horizon, not a mirrored ground


def test_homography_guard_rejects_rays_missing_the_plane_and_unbounded_or_outside_coordinates():
    k_inv = np.linalg.inv(np.array([[400.0, 0, 239.5], [0, 400.0, 239.5], [0, 0, 1]]))
    down = NADIR.as_matrix()
    assert _plane_homography(down, k_inv, 0, 480, 0, 480) is not None
    up = np.eye(3)  # looking up: w > 0 everywhere
    assert _plane_homography(up, k_inv, 0, 480, 0, 480) is None
    grazing = (Rotation.from_euler("x", 89.99, degrees=True) * NADIR).as_matrix()  # rays hit ~1e5 away
    assert _plane_homography(np.diag([1000.0, 1000.0, 1.0]) @ grazing, k_inv, 0, 480, 0, 480) is None
    # a plane region partly outside the texture is refused when a texture shape is given
    shift = np.array([[1.0, 0, -5.0], [0, 1.0, 0], [0, 0, 1.0]])  # x < 0 for the left part of the image
    M = shift @ np.diag([-100.0, 100.0, 1.0]) @ down
    assert _plane_homography(M, k_inv, 0, 480, 0, 480) is not None
    assert _plane_homography(M, k_inv, 0, 480, 0, 480, inside=(4096, 4096)) is None


@pytest.mark.parametrize("z", [0.35, 0.6, 0.9])
def test_low_views_have_no_border_rows(z):
    """OpenCV 5.1's warpPerspective + BORDER_CONSTANT filled whole outermost rows with the border value
    for some such views; the fast path avoids that mode (module docstring of sitl.camera.render)."""
    fast, _ = _pair()
    for k in range(12):
        Rec = (Rotation.from_euler("z", 30 * k, degrees=True) * Rotation.from_euler("y", 20 + 2 * k, degrees=True)
               * NADIR).as_matrix()
        p = np.array([17.0 + k, 78.0 - 3 * k, z])
        g = fast._render_ground(Rec, p)
        assert np.abs(g - _exact_ground(fast, Rec, p)).max() <= 1.0


def test_pad_centre_projection_is_project_points():
    from sitl.camera.rays import project_points

    fast, slow = _pair()
    rng = np.random.default_rng(9)
    pts = np.concatenate([rng.normal(0, 3, (200, 3)), [[0.0, 0.0, 0.0], [1.0, 2.0, 1e-10], [0.3, -0.2, -1.0]]])
    for q in pts:
        ref = project_points(fast.cam, q.reshape(1, 3))[0]
        for sim in (fast, slow):
            got = sim._project_one(q)
            assert np.array_equal(np.isnan(got), np.isnan(ref))
            assert np.allclose(got[np.isfinite(ref)], ref[np.isfinite(ref)], rtol=0, atol=1e-9)
