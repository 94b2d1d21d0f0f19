"""The rendered downward camera (thesis 4.2, 4.3.1): ground truth pose in, 8-bit grey image out.

Rendering is ray-plane intersection done as one 3x3 homogeneous transform of
a precomputed per-pixel ray map (distortion and fisheye live entirely in the
ray map, computed once), followed by ``cv2.remap`` of a texture:

- ground plane z_E = 0: a seamless clutter tile, map computed on an 8-px grid
  and upsampled (the ground needs no sub-pixel accuracy);
- pad deck plane z_M = 0: exact per-pixel map, but only inside the pad's
  bounding box, sampling the mip level whose texel matches the pixel footprint
  (area-correct edges -> unbiased corners).

Fast path (the same images, less the ground map's interpolation error): for an
undistorted pinhole camera the ray map is exactly K^-1 [u v 1]^T (4.8)-(4.9),
so a plane's texture coordinates are the homography M K^-1 of the pixel and
``cv2.warpPerspective`` samples the texture in one call, without building maps
(and exactly, where the ground's map was interpolated from the 8-px grid).  It
is taken only where every pixel's ray hits the plane's front (see
:func:`_plane_homography`) and, for the ground, lands inside the texture; rays
above the horizon and distorted or fisheye cameras use the ray maps.  It never
uses ``BORDER_CONSTANT``: OpenCV 5.1's warpPerspective was measured to return
the border value for whole outermost rows / columns of the image for mappings
that lie well inside the texture (47 of 200 random ground views tilted up to
40 deg, all of them below 1 m).  The pad levels are instead framed with
``_PAD_FRAME`` texels of the off-deck value and sampled with ``BORDER_REPLICATE``,
which is the same thing: any ray off the deck reads -1.

Then motion blur (camera motion during the exposure), exposure gain with
per-frame jitter, black level and sensor noise (a pre-drawn seeded bank).

``t_s`` passed to :meth:`CameraSim.render` is the capture instant: the middle
of the exposure (blur is symmetric about it).

A caller that only needs frames showing the pad (the lockstep harness) uses
:meth:`CameraSim.render_if_pad`: it returns None, and skips the frame while
still drawing its random numbers, when :meth:`CameraSim.pad_in_frame` (the
same pad region test ``render`` applies) says no pad pixel would be drawn.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Iterable, Literal

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from .config import CameraConfig, PadConfig, load_camera_config, load_pad_config
from .rays import pixel_rays, project_points
from .textures import ground_tile, mip_pyramid, render_pad_texture

_COARSE = 8
_GROUND_TILE_TEXELS = 2048
_NOISE_BANK = 6
_OUTSIDE = -1.0e5
_W_HIT = -1.0e-7  # a ray hits a plane's front where its homogeneous w is below this (as _plane_map)
_PAD_FRAME = 2  # texels of the off-deck value (-1) around each framed pad level (fast path)
_PAD_OFF_DECK = -1.0


@dataclass(frozen=True, eq=False)
class CameraMotion:
    """Camera motion during the exposure, in the camera frame C.

    ``omega_c_radps``: angular velocity of C; ``v_c_mps``: velocity of the
    camera relative to the scene (world, or the deck for the pad region).
    """

    omega_c_radps: np.ndarray
    v_c_mps: np.ndarray

    @staticmethod
    def from_body(
        R_e_q: Rotation, omega_q_radps: np.ndarray, v_e_mps: np.ndarray, R_q_c: Rotation,
        v_scene_e_mps: np.ndarray | None = None,
    ) -> "CameraMotion":
        """From the vehicle's truth (body rates in Q, velocity in E) and the extrinsic R_q_c."""
        v = np.asarray(v_e_mps, float) - (0.0 if v_scene_e_mps is None else np.asarray(v_scene_e_mps, float))
        R_c_q = R_q_c.inv()
        return CameraMotion(
            omega_c_radps=R_c_q.apply(np.asarray(omega_q_radps, float)),
            v_c_mps=(R_c_q * R_e_q.inv()).apply(v),
        )


# Caches: textures and ray maps are pure functions of (frozen, hashable) configs and a seed, and
# cost ~1 s to build; tests and campaigns build many CameraSims with the same ones.
@functools.lru_cache(maxsize=8)
def _ray_maps(cam: CameraConfig) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
    W, H = cam.width_px, cam.height_px
    uu, vv = np.meshgrid(np.arange(W, dtype=np.float64), np.arange(H, dtype=np.float64))
    rays, ok = pixel_rays(cam, uu, vv)
    full = np.ascontiguousarray(rays, dtype=np.float32)
    mask = None if ok.all() else ok.astype(np.float32)
    # coarse grid aligned with cv2.resize's INTER_LINEAR sampling: dst x <- src (x + 0.5)/S - 0.5
    cw, ch = -(-W // _COARSE), -(-H // _COARSE)
    cuu, cvv = np.meshgrid(_COARSE * np.arange(cw) + (_COARSE - 1) / 2.0, _COARSE * np.arange(ch) + (_COARSE - 1) / 2.0)
    crays, _ = pixel_rays(cam, cuu, cvv)
    for a in (full, crays):
        a.setflags(write=False)
    return full, mask, np.ascontiguousarray(crays, dtype=np.float32)


@functools.lru_cache(maxsize=8)
def _pinhole_k_inv(cam: CameraConfig) -> np.ndarray | None:
    """K^-1 when the camera's ray map is exactly K^-1 [u v 1]^T (pinhole, no distortion), else None."""
    if cam.model != "pinhole" or any(float(d) != 0.0 for d in cam.dist):
        return None
    k_inv = np.linalg.inv(cam.K)
    k_inv.setflags(write=False)
    return k_inv


def _plane_homography(
    M: np.ndarray, k_inv: np.ndarray, r0: int, r1: int, c0: int, c1: int, inside: tuple[int, int] | None = None,
) -> np.ndarray | None:
    """The homography from pixels (x, y) of the image region rows r0:r1, cols c0:c1 (x = u - c0,
    y = v - r0) to texture coordinates, ``M K^-1 T(c0, r0)``, for ``cv2.warpPerspective`` with
    ``WARP_INVERSE_MAP``; None unless every pixel's ray hits the plane with bounded coordinates
    (and, given a texture shape ``inside`` = (rows, cols), lands where bilinear sampling needs no border).

    ``_plane_map`` rejects rays with w >= 0 (they miss the plane: above its horizon), which a
    homography would instead mirror onto the plane.  w is affine in (u, v), so w < 0 at the four
    corner pixels means w < 0 at every pixel; the region then maps onto the convex quadrilateral
    of its corners' images, so bounding those bounds every pixel's coordinates (the map path
    clips them to 1e5 texels; the fixed-point remap inside warpPerspective needs them bounded).
    """
    H = M @ k_inv @ np.array([[1.0, 0.0, c0], [0.0, 1.0, r0], [0.0, 0.0, 1.0]])
    x1, y1 = c1 - c0 - 1.0, r1 - r0 - 1.0
    h = H @ np.array([[0.0, x1, 0.0, x1], [0.0, 0.0, y1, y1], [1.0, 1.0, 1.0, 1.0]])
    w = h[2]
    if not (np.all(w < _W_HIT) and np.all(np.abs(h[:2]) < -_OUTSIDE * -w)):
        return None
    if inside is not None:
        x, y = h[0] / w, h[1] / w
        if not (np.all(x >= 0.0) and np.all(x <= inside[1] - 2.0) and np.all(y >= 0.0) and np.all(y <= inside[0] - 2.0)):
            return None
    return H


@functools.lru_cache(maxsize=8)
def _pad_levels(pad: PadConfig) -> list[np.ndarray]:
    return [np.ascontiguousarray(lv, dtype=np.float32) for lv in mip_pyramid(render_pad_texture(pad))]


@functools.lru_cache(maxsize=8)
def _framed_pad_levels(pad: PadConfig) -> list[np.ndarray]:
    """:func:`_pad_levels` each framed by ``_PAD_FRAME`` texels of ``_PAD_OFF_DECK`` (fast path)."""
    out = []
    for lv in _pad_levels(pad):
        f = cv2.copyMakeBorder(lv, *(4 * [_PAD_FRAME]), cv2.BORDER_CONSTANT, value=_PAD_OFF_DECK)
        f.setflags(write=False)
        out.append(f)
    return out


@functools.lru_cache(maxsize=8)
def _ground(seed: int, texel_m: float, clutter: int) -> np.ndarray:
    tile = ground_tile(np.random.default_rng(seed), _GROUND_TILE_TEXELS, texel_m, clutter)
    g = np.ascontiguousarray(np.tile(tile, (2, 2)))
    g.setflags(write=False)
    return g


def _as_matrix(R: Rotation | np.ndarray) -> np.ndarray:
    return R.as_matrix() if isinstance(R, Rotation) else np.asarray(R, dtype=np.float64).reshape(3, 3)


class CameraSim:
    """Renders what the downward camera sees from the true poses at one capture instant.

    ``CameraSim(camera_cfg, pad_cfg, rng)``; configs may also be given by name
    (``"ueye752"``, ``"default"``).  ``rng`` seeds the ground texture, the
    noise bank and the per-frame gain / delay draws.
    """

    def __init__(
        self,
        camera_cfg: CameraConfig | str,
        pad_cfg: PadConfig | str,
        rng: np.random.Generator,
        *,
        vision_dropouts: Iterable[tuple[float, float]] = (),
        dropout_mode: Literal["no_pad", "black"] = "black",
        delay_s: float | None = None,
        delay_jitter_s: float | None = None,
        rate_hz: float | None = None,
        ground_variants: int | None = None,
        homographies: bool = True,
    ) -> None:
        """``ground_variants``: draw the ground texture from that many fixed variants instead of a
        fresh one per ``rng`` (a campaign's hundreds of landings then share a few landing sites,
        whose textures are built once per process: building one costs ~0.45 s, a tenth of a
        rendered landing).  ``None`` (default): a texture of its own for every seed.
        ``homographies``: take the undistorted-pinhole fast path where it applies (module
        docstring); False renders every frame through the ray maps (tests compare the two)."""
        if ground_variants is not None and int(ground_variants) < 1:
            raise ValueError(f"ground_variants must be >= 1 or None, got {ground_variants!r}")
        cam = load_camera_config(camera_cfg) if isinstance(camera_cfg, str) else camera_cfg
        pad = load_pad_config(pad_cfg) if isinstance(pad_cfg, str) else pad_cfg
        self.cam = cam
        self.pad = pad
        self.rate_hz = float(rate_hz if rate_hz is not None else cam.rate_hz)
        self.delay_s = float(delay_s if delay_s is not None else cam.sensor.delay_s)
        self.delay_jitter_s = float(delay_jitter_s if delay_jitter_s is not None else cam.sensor.delay_jitter_s)
        self.vision_dropouts = tuple((float(a), float(b)) for a, b in vision_dropouts)
        self.dropout_mode = dropout_mode
        # independent child streams: changing the noise draw count never changes the texture
        tex_rng, noise_rng, self._gain_rng, self._delay_rng, self._pick_rng = rng.spawn(5)
        W, H = cam.width_px, cam.height_px
        self.shape = (H, W)

        self._rays, self._valid_mask, self._crays = _ray_maps(cam)
        self._k_inv = _pinhole_k_inv(cam) if homographies and self._valid_mask is None else None
        self._pad_levels = _pad_levels(pad)
        self._framed_levels = _framed_pad_levels(pad) if self._k_inv is not None else None
        self._pad_hw = self._pad_levels[0].shape
        # The draw is made either way, so the noise / gain / delay streams never depend on the choice.
        ground_seed = int(tex_rng.integers(0, 2**63 - 1))
        if ground_variants is not None:
            ground_seed %= int(ground_variants)
        self._ground = _ground(ground_seed, cam.sensor.ground_texel_m, cam.sensor.ground_clutter)
        self._tile_m = _GROUND_TILE_TEXELS * cam.sensor.ground_texel_m
        s = cam.sensor
        self._noise = [
            (noise_rng.standard_normal((H, W)) * s.noise_std_dn + s.black_level).astype(np.float32)
            for _ in range(_NOISE_BANK)
        ]
        self.frames_rendered = 0
        self.frames_skipped = 0  # captured but not rendered (see skip)

    @classmethod
    def from_scenario(cls, scenario: object, rng: np.random.Generator, **kw: object) -> "CameraSim":
        """Build from a ``sitl.scenario.Scenario``: its camera / pad names, camera rate and delay, and
        ``vision_dropouts`` (read with getattr, so older scenarios without a field still work)."""
        args = dict(
            vision_dropouts=tuple(getattr(scenario, "vision_dropouts", ()) or ()),
            delay_s=getattr(scenario, "camera_delay_s", None),
            delay_jitter_s=getattr(scenario, "camera_delay_jitter_s", None),
            rate_hz=getattr(scenario, "camera_rate_hz", None),
        )
        args.update(kw)
        pad: PadConfig | str = getattr(scenario, "pad", "default")
        decoy = getattr(scenario, "decoy_pad", None)
        if decoy:  # a second pad beside the real one (only then: without it the pad is the named one)
            from .config import with_decoy

            pad = with_decoy(load_pad_config(pad), load_pad_config(decoy), tuple(getattr(scenario, "decoy_offset_m")),
                             same_ids=bool(getattr(scenario, "decoy_same_ids", False)))
        return cls(getattr(scenario, "camera", "thesis65"), pad, rng, **args)  # type: ignore[arg-type]

    # -- timing -------------------------------------------------------------------------------
    @property
    def period_s(self) -> float:
        return 1.0 / self.rate_hz

    def sample_delay_s(self) -> float:
        """Capture-to-delivery delay for one frame: fixed + Gaussian jitter, never negative."""
        return max(0.0, self.delay_s + self.delay_jitter_s * float(self._delay_rng.standard_normal()))

    def in_dropout(self, t_s: float) -> bool:
        return any(a <= t_s < a + d for a, d in self.vision_dropouts)

    # -- rendering ----------------------------------------------------------------------------
    def render(
        self,
        R_e_c: Rotation | np.ndarray,
        p_e_c_m: np.ndarray,
        R_e_m: Rotation | np.ndarray,
        p_e_m: np.ndarray,
        *,
        t_s: float,
        motion: CameraMotion | None = None,
    ) -> np.ndarray:
        """One frame (H x W uint8) seen from camera pose (R_e_c, p_e_c_m) with the pad at (R_e_m, p_e_m)."""
        Rec, p, Rem, pm = self._poses(R_e_c, p_e_c_m, R_e_m, p_e_m)
        return self._render(Rec, p, self._pad_box(t_s, Rec, p, Rem, pm), Rem, pm, self.in_dropout(t_s), motion)

    def render_if_pad(
        self, R_e_c: Rotation | np.ndarray, p_e_c_m: np.ndarray, R_e_m: Rotation | np.ndarray, p_e_m: np.ndarray,
        *, t_s: float, motion: CameraMotion | None = None,
    ) -> np.ndarray | None:
        """:meth:`render` when :meth:`pad_in_frame`, else :meth:`skip` and None (the pad test done once)."""
        Rec, p, Rem, pm = self._poses(R_e_c, p_e_c_m, R_e_m, p_e_m)
        box = self._pad_box(t_s, Rec, p, Rem, pm)
        if box is None:
            self.skip(t_s=t_s)
            return None
        return self._render(Rec, p, box, Rem, pm, False, motion)

    @staticmethod
    def _poses(R_e_c, p_e_c_m, R_e_m, p_e_m) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:  # noqa: ANN001
        return (_as_matrix(R_e_c), np.asarray(p_e_c_m, dtype=np.float64).reshape(3),
                _as_matrix(R_e_m), np.asarray(p_e_m, dtype=np.float64).reshape(3))

    def _render(
        self, Rec: np.ndarray, p: np.ndarray, box: tuple | None, Rem: np.ndarray, pm: np.ndarray, dropout: bool,
        motion: CameraMotion | None,
    ) -> np.ndarray:
        """Ground, the pad in ``box`` (from :meth:`_pad_roi`; None = no pad), blur, photometry."""
        if dropout and self.dropout_mode == "black":
            return self._finish(np.zeros(self.shape, np.float32), blackout=True)
        img = self._render_ground(Rec, p)
        depth = max(p[2], 0.05)
        if box is not None:
            depth = self._render_pad(img, box, Rec, p, Rem, pm)
        if motion is not None:
            img = self._motion_blur(img, motion, depth)
        return self._finish(img)

    def pad_in_frame(
        self, R_e_c: Rotation | np.ndarray, p_e_c_m: np.ndarray, R_e_m: Rotation | np.ndarray, p_e_m: np.ndarray,
        *, t_s: float,
    ) -> bool:
        """Whether :meth:`render` with these poses would draw any pad pixel.

        False exactly when ``render`` skips the pad: a vision dropout, the camera at or below the deck
        plane, or the pad's region of interest (the same coarse-grid test ``render`` uses, with its
        margins) empty.  Motion blur cannot bring an undrawn pad in: it only smears drawn pixels.
        A frame for which this is False shows only ground (or is black).
        """
        return self._pad_box(t_s, *self._poses(R_e_c, p_e_c_m, R_e_m, p_e_m)) is not None

    def _pad_box(self, t_s: float, Rec: np.ndarray, p: np.ndarray, Rem: np.ndarray, pm: np.ndarray) -> tuple | None:
        """The pad's region of interest (:meth:`_pad_roi`) at ``t_s``, None in a vision dropout: the one
        test ``render``, ``render_if_pad`` and ``pad_in_frame`` share."""
        return None if self.in_dropout(t_s) else self._pad_roi(Rec, p, Rem, pm)

    def skip(self, *, t_s: float) -> None:
        """Account for a frame captured at ``t_s`` but not rendered (the caller knows it shows no pad).

        Draws the same per-frame random numbers :meth:`render` would, so the frames rendered after a
        skipped one are bit-identical to those of a CameraSim that rendered every frame.
        """
        self._photometric(self.in_dropout(t_s) and self.dropout_mode == "black")
        self.frames_skipped += 1

    def render_from_body(
        self, R_e_q: Rotation, p_e_q_m: np.ndarray, R_e_m: Rotation, p_e_m: np.ndarray, *, t_s: float,
        motion: CameraMotion | None = None,
    ) -> np.ndarray:
        """Convenience: camera pose from the body pose and this camera's extrinsic T_C^Q (4.12)."""
        R_q_c = Rotation.from_matrix(self.cam.R_q_c_matrix)
        R_e_c = R_e_q * R_q_c
        p_e_c = np.asarray(p_e_q_m, float) + R_e_q.apply(np.asarray(self.cam.t_q_c_m, float))
        return self.render(R_e_c, p_e_c, R_e_m, p_e_m, t_s=t_s, motion=motion)

    def _render_ground(self, Rec: np.ndarray, p: np.ndarray) -> np.ndarray:
        H, W = self.shape
        res = self.cam.sensor.ground_texel_m
        T = self._tile_m
        pz = p[2]
        if pz <= 1e-3:  # camera at or below the ground: it sees nothing useful
            return np.zeros((H, W), np.float32)
        ox = math.floor((p[0] - T / 2.0) / T) * T
        oy = math.ceil((p[1] + T / 2.0) / T) * T
        A = np.array(
            [[-pz / res, 0.0, (p[0] - ox) / res - 0.5], [0.0, pz / res, (oy - p[1]) / res - 0.5], [0.0, 0.0, 1.0]]
        )
        sky = float(self.cam.sensor.sky_dn)
        if self._k_inv is not None:
            Hg = _plane_homography(A @ Rec, self._k_inv, 0, H, 0, W, inside=self._ground.shape)
            if Hg is not None:  # every pixel inside the texture: the border mode never applies
                g = cv2.warpPerspective(self._ground, Hg, (W, H), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                                        borderMode=cv2.BORDER_REPLICATE)
                return g.astype(np.float32)
        mx, my = self._plane_map(self._crays, (A @ Rec).astype(np.float32))
        mx = cv2.resize(mx, (W, H), interpolation=cv2.INTER_LINEAR)
        my = cv2.resize(my, (W, H), interpolation=cv2.INTER_LINEAR)
        g = cv2.remap(self._ground, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=sky)
        return g.astype(np.float32)

    @staticmethod
    def _plane_map(rays: np.ndarray, M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Texture coordinates of rays hitting a plane: homogeneous transform, divide, reject upward rays."""
        h = cv2.transform(rays, M)  # float32, like rays and M
        w = h[..., 2]
        up = w >= -1e-7
        w[up] = -1.0  # in place: h is ours; the divisions below are then safe
        mx = np.divide(h[..., 0], w)
        my = np.divide(h[..., 1], w)
        mx[up] = _OUTSIDE
        my[up] = _OUTSIDE
        np.clip(mx, _OUTSIDE, -_OUTSIDE, out=mx)
        np.clip(my, _OUTSIDE, -_OUTSIDE, out=my)
        return mx, my

    def _pad_matrix(self, Rec: np.ndarray, p: np.ndarray, Rem: np.ndarray, pm: np.ndarray, level: int) -> np.ndarray | None:
        x0, x1, y0, y1 = self.pad.deck_m
        t = self.pad.texel_m
        Rme = Rem.T
        q = Rme @ (p - pm)  # camera position in M
        if q[2] <= 1e-4:  # camera at or below the deck plane
            return None
        rows = np.array([[0.0, q[2] / t, (y1 - q[1]) / t - 0.5], [q[2] / t, 0.0, (x1 - q[0]) / t - 0.5], [0.0, 0.0, 1.0]])
        s = 0.5**level
        rows[0] = rows[0] * s + (0.5 * s - 0.5) * rows[2]
        rows[1] = rows[1] * s + (0.5 * s - 0.5) * rows[2]
        return rows @ Rme @ Rec

    def _pad_roi(
        self, Rec: np.ndarray, p: np.ndarray, Rem: np.ndarray, pm: np.ndarray
    ) -> tuple[int, int, int, int, np.ndarray] | None:
        """The image rows r0:r1, cols c0:c1 that may show the pad, and its level-0 map M0; None = no pad."""
        M0 = self._pad_matrix(Rec, p, Rem, pm, 0)
        if M0 is None:
            return None
        th, tw = self._pad_hw
        mx, my = self._plane_map(self._crays, M0.astype(np.float32))
        inside = (mx > -_COARSE * 4) & (mx < tw + _COARSE * 4) & (my > -_COARSE * 4) & (my < th + _COARSE * 4)
        # the coarse grid can step over a small pad: also mark the cell where the pad centre projects
        H, W = self.shape
        centre = self._project_one(Rec.T @ (pm - p))
        rows_any = np.flatnonzero(inside.any(axis=1))
        cols_any = np.flatnonzero(inside.any(axis=0))
        boxes = []
        if len(rows_any):
            boxes.append((rows_any[0] - 1, rows_any[-1] + 2, cols_any[0] - 1, cols_any[-1] + 2))
        if np.all(np.isfinite(centre)) and -W < centre[0] < 2 * W and -H < centre[1] < 2 * H:
            ci, cj = int(centre[1] // _COARSE), int(centre[0] // _COARSE)
            boxes.append((ci - 2, ci + 3, cj - 2, cj + 3))
        if not boxes:
            return None
        r0 = max(min(b[0] for b in boxes) * _COARSE, 0)
        r1 = min(max(b[1] for b in boxes) * _COARSE, H)
        c0 = max(min(b[2] for b in boxes) * _COARSE, 0)
        c1 = min(max(b[3] for b in boxes) * _COARSE, W)
        if r1 <= r0 or c1 <= c0:
            return None
        return int(r0), int(r1), int(c0), int(c1), M0

    def _project_one(self, p_c: np.ndarray) -> np.ndarray:
        """One point in C -> pixel, as ``project_points``; for the undistorted pinhole written out in
        floats (4.3)-(4.4), (4.8)-(4.9): the same numbers without the array machinery (~35 us/frame)."""
        if self._k_inv is None:
            return project_points(self.cam, p_c.reshape(1, 3))[0]
        x, y, z = float(p_c[0]), float(p_c[1]), float(p_c[2])
        if not z > 1e-9:
            return np.array([math.nan, math.nan])
        c = self.cam
        return np.array([c.fx_px * (x / z) + c.cx_px, c.fy_px * (y / z) + c.cy_px])

    def _render_pad(
        self, img: np.ndarray, box: tuple[int, int, int, int, np.ndarray], Rec: np.ndarray, p: np.ndarray,
        Rem: np.ndarray, pm: np.ndarray,
    ) -> float:
        """Composite the pad into ``img`` in place inside ``box`` (:meth:`_pad_roi`); returns the
        camera-to-pad depth (for blur)."""
        r0, r1, c0, c1, M0 = box
        rays = self._rays[r0:r1, c0:c1]
        # mip level from the pixel footprint (texels per pixel) at the ROI's middle
        ri, ci = (r1 - r0) // 2, (c1 - c0) // 2
        trip = np.stack([rays[ri, ci], rays[ri, min(ci + 1, c1 - c0 - 1)], rays[min(ri + 1, r1 - r0 - 1), ci]])
        hh = trip.astype(np.float64) @ M0.T
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = hh[:, :2] / hh[:, 2:3]
        fp = max(np.linalg.norm(uv[1] - uv[0]), np.linalg.norm(uv[2] - uv[0]))
        level = 0
        if np.isfinite(fp) and fp > 1.0:
            level = min(int(math.floor(math.log2(fp))), len(self._pad_levels) - 1)
        M = M0 if level == 0 else self._pad_matrix(Rec, p, Rem, pm, level)
        Hp = None if self._k_inv is None else _plane_homography(M, self._k_inv, r0, r1, c0, c1)
        if Hp is not None:
            Hp[:2] += _PAD_FRAME * Hp[2]  # framed texture: coordinates shifted by the frame
            padv = cv2.warpPerspective(self._framed_levels[level], Hp, (c1 - c0, r1 - r0),
                                       flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP, borderMode=cv2.BORDER_REPLICATE)
        else:
            pmx, pmy = self._plane_map(rays, M.astype(np.float32))
            padv = cv2.remap(self._pad_levels[level], pmx, pmy, cv2.INTER_LINEAR,
                             borderMode=cv2.BORDER_CONSTANT, borderValue=_PAD_OFF_DECK)
        # deck texels are >= 0; rays off the deck sample the -1 border (also blended at the deck's edge)
        np.copyto(img[r0:r1, c0:c1], padv * 255.0, where=padv >= 0.0)
        depth = float(np.linalg.norm(pm - p))
        return depth

    def _motion_blur(self, img: np.ndarray, motion: CameraMotion, depth_m: float) -> np.ndarray:
        """Linear blur along the image motion of the scene point on the optical axis during the exposure."""
        T = self.cam.sensor.exposure_s
        if T <= 0.0:
            return img
        X = np.array([0.0, 0.0, max(depth_m, 0.05)])
        w = np.asarray(motion.omega_c_radps, float)
        v = np.asarray(motion.v_c_mps, float)
        Xdot = -v - np.cross(w, X)  # a static point seen from a moving, rotating camera
        ends = project_points(self.cam, np.stack([X - 0.5 * T * Xdot, X + 0.5 * T * Xdot]))
        if not np.all(np.isfinite(ends)):
            return img
        d = ends[1] - ends[0]
        L = float(np.hypot(*d))
        if L < 0.5:
            return img
        L = min(L, 60.0)
        k = 2 * int(math.ceil(L / 2.0)) + 1
        ker = np.zeros((k, k), np.float32)
        n = max(2, int(math.ceil(L * 4)))
        c = (k - 1) / 2.0
        dirv = d / max(np.hypot(*d), 1e-12)
        for s in np.linspace(-L / 2.0, L / 2.0, n):
            x, y = c + s * dirv[0], c + s * dirv[1]
            x0, y0 = int(math.floor(x)), int(math.floor(y))
            fx, fy = x - x0, y - y0
            for (yy, xx, wgt) in ((y0, x0, (1 - fx) * (1 - fy)), (y0, x0 + 1, fx * (1 - fy)),
                                  (y0 + 1, x0, (1 - fx) * fy), (y0 + 1, x0 + 1, fx * fy)):
                if 0 <= yy < k and 0 <= xx < k:
                    ker[yy, xx] += wgt
        ker /= ker.sum()
        return cv2.filter2D(img, -1, ker, borderType=cv2.BORDER_REPLICATE)

    def _photometric(self, blackout: bool) -> tuple[float, np.ndarray]:
        """This frame's exposure gain and noise image: the only per-frame random draws of a render."""
        s = self.cam.sensor
        gain = 0.0 if blackout else max(0.0, s.gain * (1.0 + s.gain_jitter * float(self._gain_rng.standard_normal())))
        return gain, self._noise[int(self._pick_rng.integers(0, _NOISE_BANK))]

    def _finish(self, img: np.ndarray, blackout: bool = False) -> np.ndarray:
        gain, noise = self._photometric(blackout)
        self.frames_rendered += 1
        if self._valid_mask is None:
            # one pass: saturate_cast rounds to nearest, so -0.5 makes it the truncation below (clip, then
            # astype) up to float rounding (~4 pixels in a million differ by 1 DN, on exact .0 values)
            return cv2.addWeighted(img, gain, noise, 1.0, -0.5, dtype=cv2.CV_8U)
        out = cv2.multiply(cv2.scaleAdd(img, gain, noise), self._valid_mask)
        return np.clip(out, 0.0, 255.0, out=out).astype(np.uint8)

