"""Textures for the rendered camera: tag36h11 bitmaps, the pad deck, the ground.

Tag bitmaps come from OpenCV's ``DICT_APRILTAG_36h11`` which stores the
official tag images rotated by 180 degrees (measured, issue 4): we rotate them
back, so a rendered tag has the yaw the AprilTag detector reports.

Tags are drawn with exact area coverage (each texel gets the fraction of it
covered by black cells), so edges sit where the geometry says to a small
fraction of a texel: the corner-convention tests rely on that.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import scipy.fft

from .config import PadConfig, TagConfig

_DICTS: dict[str, int] = {"tag36h11": cv2.aruco.DICT_APRILTAG_36h11}


def tag_bitmap(tag_id: int, family: str = "tag36h11") -> np.ndarray:
    """The official 10x10-cell tag image (white quiet border, black border, 6x6 data) as 0/1 floats.

    Row 0 is the top of the printed tag.  1 = white.
    """
    d = cv2.aruco.getPredefinedDictionary(_DICTS[family])
    inner = cv2.aruco.generateImageMarker(d, int(tag_id), 8)  # 8x8 cells incl. black border
    inner = np.rot90(inner, 2)  # OpenCV's bitmaps are the official images rotated 180 deg
    out = np.ones((10, 10), dtype=np.float32)
    out[1:9, 1:9] = (inner > 127).astype(np.float32)
    return out


def _overlap_matrix(n_texels: int, start_tex: float, cell_tex: float, n_cells: int) -> np.ndarray:
    """A[k, i] = fraction of texel k (edges k, k+1) covered by cell i (edges start + i*c .. +c)."""
    k = np.arange(n_texels, dtype=np.float64)[:, None]
    lo = start_tex + cell_tex * np.arange(n_cells, dtype=np.float64)[None, :]
    hi = lo + cell_tex
    return np.clip(np.minimum(k + 1.0, hi) - np.maximum(k, lo), 0.0, 1.0)


def render_pad_texture(pad: PadConfig) -> np.ndarray:
    """Pad deck texture, float32 reflectance in [0, 1].

    Texture axes: column u grows along -y_M, row v along -x_M (so the image's
    top is the pad's forward side).  Texel (row r, col c) covers
    x_M in [x_max - (r+1) t, x_max - r t], y_M in [y_max - (c+1) t, y_max - c t].
    """
    x0, x1, y0, y1 = pad.deck_m
    t = pad.texel_m
    h = int(math.ceil((x1 - x0) / t - 1e-9))
    w = int(math.ceil((y1 - y0) / t - 1e-9))
    tex = np.full((h, w), pad.deck_albedo, dtype=np.float32)
    for tag in pad.tags:
        _draw_tag(tex, tag, pad, h, w)
    return tex


def _draw_tag(tex: np.ndarray, tag: TagConfig, pad: PadConfig, h: int, w: int) -> None:
    x0, x1, y0, y1 = pad.deck_m
    t = pad.texel_m
    bm = tag_bitmap(tag.id, pad.family)
    cell = tag.size_m / 8.0 / t  # texels per cell
    yaw = tag.yaw_deg % 360.0
    quarter = round(yaw / 90.0)
    axis_aligned = abs(yaw - 90.0 * quarter) < 1e-9
    # tag outer box (10 cells) centre in texture coordinates (edge convention: texel k spans [k, k+1])
    cu = (y1 - tag.y_m) / t
    cv = (x1 - tag.x_m) / t
    half = 5.0 * cell
    if axis_aligned:
        # positive yaw turns the tag counter-clockwise seen from above (+z_M), which in the
        # texture (x_M up, y_M left) is counter-clockwise on screen too: np.rot90 k=+1.
        img = np.rot90(bm, quarter % 4)
        r0 = max(int(math.floor(cv - half)), 0)
        r1 = min(int(math.ceil(cv + half)), h)
        c0 = max(int(math.floor(cu - half)), 0)
        c1 = min(int(math.ceil(cu + half)), w)
        Ay = _overlap_matrix(r1 - r0, cv - half - r0, cell, 10)
        Ax = _overlap_matrix(c1 - c0, cu - half - c0, cell, 10)
        cover = Ay @ np.ones((10, 10)) @ Ax.T  # fraction covered by the tag box at all
        val = Ay @ img.astype(np.float64) @ Ax.T  # white fraction
        patch = tex[r0:r1, c0:c1]
        # inside the tag box: black cells are 0, white cells are the deck's albedo
        patch[...] = (patch * (1.0 - cover) + pad.deck_albedo * val).astype(np.float32)
        return
    # arbitrary yaw: draw axis-aligned at 4x, rotate with bilinear interpolation (rare; slightly softer)
    ss = 4
    side = int(math.ceil(2 * half * math.sqrt(2.0))) + 4
    big = np.full((side * ss, side * ss), 1.0, dtype=np.float32)
    cb = side * ss / 2.0
    Ay = _overlap_matrix(side * ss, cb - half * ss, cell * ss, 10)
    cover = Ay @ np.ones((10, 10)) @ Ay.T
    val = Ay @ bm.astype(np.float64) @ Ay.T
    big = (big * (1 - cover) + val).astype(np.float32)
    M = cv2.getRotationMatrix2D((cb, cb), yaw, 1.0 / ss)  # +angle = counter-clockwise on screen
    # map big's centre to the tag centre (pixel-centre coordinates: edge coordinate - 0.5)
    M[:, 2] = np.array([cu - 0.5, cv - 0.5]) - M[:, :2] @ np.array([cb - 0.5, cb - 0.5])
    rot = cv2.warpAffine(big, M, (w, h), flags=cv2.INTER_LINEAR, borderValue=1.0)
    tex[...] = np.minimum(tex, (rot * pad.deck_albedo).astype(np.float32))


def mip_pyramid(tex: np.ndarray, min_side: int = 8) -> list[np.ndarray]:
    """Area-averaged levels; level L texel (r, c) centre = level-0 coords (2^L (r + 0.5) - 0.5)."""
    levels = [tex]
    while min(levels[-1].shape) // 2 >= min_side:
        a = levels[-1]
        hh, ww = (a.shape[0] // 2) * 2, (a.shape[1] // 2) * 2
        a = a[:hh, :ww]
        levels.append(0.25 * (a[0::2, 0::2] + a[1::2, 0::2] + a[0::2, 1::2] + a[1::2, 1::2]))
    return levels


def ground_tile(rng: np.random.Generator, n: int, texel_m: float, n_clutter: int) -> np.ndarray:
    """A seamless (periodic) ground tile: 1/f-ish texture plus clutter, uint8.

    Clutter: boxes, roads, blobs and tag-like black squares filled with random
    bit patterns, so the false-detection test has something to be fooled by.
    """
    white = rng.standard_normal((n, n), dtype=np.float32)
    fy = np.fft.fftfreq(n).astype(np.float32)[:, None]
    fx = np.fft.rfftfreq(n).astype(np.float32)[None, :]
    f = np.sqrt(fx * fx + fy * fy)
    f[0, 0] = 1.0
    spec = scipy.fft.rfft2(white, workers=1) / (f ** 1.1)  # periodic by construction: seamless tile
    spec[0, 0] = 0.0
    base = scipy.fft.irfft2(spec, s=(n, n), workers=1)
    base = (base - base.mean()) / (base.std() + 1e-12)
    img = np.clip(110.0 + 28.0 * base, 0, 255).astype(np.uint8)
    px_per_m = 1.0 / texel_m
    for _ in range(n_clutter):
        draw = _clutter_shape(rng, n, px_per_m)
        for ox in (-n, 0, n):  # draw every shape at its periodic copies: the tile stays seamless
            for oy in (-n, 0, n):
                draw(img, ox, oy)
    return img


def _clutter_shape(rng: np.random.Generator, n: int, px_per_m: float):
    kind = int(rng.integers(0, 5))
    cx, cy = rng.uniform(0, n, size=2)
    val = int(rng.integers(20, 236))
    if kind == 0:  # box / vehicle / crate
        a, b = rng.uniform(0.3, 4.0, size=2) * px_per_m
        ang = float(rng.uniform(0, 180))

        def draw(img: np.ndarray, ox: int, oy: int) -> None:
            box = cv2.boxPoints(((cx + ox, cy + oy), (a, b), ang)).astype(np.int32)
            cv2.fillConvexPoly(img, box, val)

    elif kind == 1:  # road / line marking
        ang_r = rng.uniform(0, math.pi)
        ln = rng.uniform(2.0, 30.0) * px_per_m
        wd = max(1, int(rng.uniform(0.05, 0.6) * px_per_m))
        dx, dy = math.cos(ang_r) * ln / 2, math.sin(ang_r) * ln / 2

        def draw(img: np.ndarray, ox: int, oy: int) -> None:
            x, y = cx + ox, cy + oy
            cv2.line(img, (int(x - dx), int(y - dy)), (int(x + dx), int(y + dy)), val, wd)

    elif kind == 2:  # bush / puddle
        rad = max(1, int(rng.uniform(0.2, 2.0) * px_per_m))

        def draw(img: np.ndarray, ox: int, oy: int) -> None:
            cv2.circle(img, (int(cx + ox), int(cy + oy)), rad, val, -1)

    elif kind == 3:  # tag-like square with a random 6x6 code (false-detection bait)
        s = max(10, int(rng.uniform(0.3, 1.5) * px_per_m))
        bits = rng.integers(0, 2, size=(6, 6)).astype(np.uint8)
        patt = np.full((10, 10), 255, np.uint8)
        patt[1:9, 1:9] = 0
        patt[2:8, 2:8] = bits * 255
        patt = cv2.resize(patt, (s, s), interpolation=cv2.INTER_NEAREST)

        def draw(img: np.ndarray, ox: int, oy: int) -> None:
            xi, yi = int(cx + ox), int(cy + oy)
            ys, xs = slice(max(yi, 0), min(yi + s, n)), slice(max(xi, 0), min(xi + s, n))
            if ys.stop > ys.start and xs.stop > xs.start:
                img[ys, xs] = patt[ys.start - yi: ys.stop - yi, xs.start - xi: xs.stop - xi]

    else:  # ring / speckle
        rad = max(1, int(rng.uniform(0.1, 0.5) * px_per_m))

        def draw(img: np.ndarray, ox: int, oy: int) -> None:
            cv2.circle(img, (int(cx + ox), int(cy + oy)), rad, val, 2)

    return draw
