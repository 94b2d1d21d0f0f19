"""Image windowing (4.2.2): a region of interest around the reprojected predicted pad centre.

(4.10)-(4.11): w_UL = P_image - half, w_BR = P_image + half, clamped to the
image; if clamping shrinks either side below ``min_fraction`` (85 % in the
thesis) the whole frame is processed instead.

Departure from 4.2.2 (``shift_inside``, on by default): a window that crosses the image border
is *shifted* inside the image, keeping its size, instead of being clamped and, below 85 %, given
up for the whole frame.  The shifted window contains every pixel of the ideal window that lies
in the image (the part beyond the border does not exist either way), so it finds whatever the
thesis's whole-frame fallback would find near the prediction, at the window's cost: the pad
near the image edge (about 4 % of tracking frames at 752x480, issue 13) no longer costs a
whole-frame search, which made the detector's p99 three times its median.  The whole frame is
still searched when the predicted centre itself is outside the image (the prediction says the
pad is not in view: no window can be trusted), and the tracker searches it after a windowed miss.
The caller may ask for a
smaller window (``size_px``; never below ``min_size_px``, never above the
configured size): the tracker sizes it to the tags worth finding at the
predicted range plus the prediction's uncertainty, because at 20 m a
376x240 window is mostly clutter and near touchdown only the small centre
tag matters.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from config.loader import param

from .camera_model import CameraModel


@dataclass(frozen=True)
class WindowConfig:
    width_px: int = param(376, min=16, max=8192, unit="px", doc="window size at most (thesis: 376 x 240)")
    height_px: int = param(240, min=16, max=8192, unit="px")
    min_fraction: float = param(0.85, min=0.0, max=1.0, doc="clamped side below this fraction -> full frame "
                                "(only without shift_inside)")
    shift_inside: bool = True  # a window crossing the border is moved inside the image, not clamped (see above)
    adaptive: bool = True
    min_size_px: int = param(96, min=16, max=4096, unit="px")
    useful_tag_px: float = param(14.0, min=6.0, max=500.0, unit="px", doc="tags smaller than this are not targeted")
    sigma_m: float = param(0.05, min=0.0, max=10.0, unit="m", doc="assumed prediction error, fixed part")
    sigma_frac: float = param(0.02, min=0.0, max=1.0, doc="assumed prediction error per metre of range")
    # 3 sigmas, not 2.5: with a Gaussian prediction error per image axis, 2.5 sigma leaves ~2.5 % of
    # frames with the pad outside the window on one of the two axes, each paying a window and then a
    # whole-frame search (the detector's p99); 3 sigma leaves ~0.5 %, under the 1 % a p99 sees (issue 13).
    n_sigma: float = param(3.0, min=0.0, max=10.0, doc="window half-size margin in prediction sigmas")


@dataclass(frozen=True)
class Window:
    x0: int
    y0: int
    x1: int
    y1: int

    @property
    def roi(self) -> tuple[int, int, int, int]:
        return (self.x0, self.y0, self.x1, self.y1)


def compute_window(
    camera: CameraModel, p_c_m: np.ndarray | None, cfg: WindowConfig, size_px: tuple[float, float] | None = None
) -> Window | None:
    """The window for a predicted pad centre ``p_c_m`` in C, or None (= process the full frame)."""
    if p_c_m is None:
        return None
    x, y, z = (float(c) for c in np.asarray(p_c_m, float).reshape(3))
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)) or (camera.model == "pinhole" and z <= 1e-3):
        return None
    uv = camera.project_one(x, y, z)  # (4.3)-(4.9)
    if not (math.isfinite(uv[0]) and math.isfinite(uv[1])):
        return None
    w, h = float(cfg.width_px), float(cfg.height_px)
    if size_px is not None:
        w = min(w, max(float(cfg.min_size_px), float(size_px[0])))
        h = min(h, max(float(cfg.min_size_px), float(size_px[1])))
    ideal_x0, ideal_y0 = uv[0] - w / 2.0, uv[1] - h / 2.0  # (4.10)
    ideal_x1, ideal_y1 = uv[0] + w / 2.0, uv[1] + h / 2.0  # (4.11)
    if cfg.shift_inside:
        if not (0.0 <= uv[0] < camera.width_px and 0.0 <= uv[1] < camera.height_px):
            return None  # the predicted centre is out of view: the whole frame
        x0, x1 = _shift_inside(ideal_x0, ideal_x1, camera.width_px)
        y0, y1 = _shift_inside(ideal_y0, ideal_y1, camera.height_px)
        if x1 - x0 >= camera.width_px and y1 - y0 >= camera.height_px:
            return None
        return Window(x0, y0, x1, y1)
    x0 = max(0, int(math.floor(ideal_x0)))
    y0 = max(0, int(math.floor(ideal_y0)))
    x1 = min(camera.width_px, int(math.ceil(ideal_x1)))
    y1 = min(camera.height_px, int(math.ceil(ideal_y1)))
    if (x1 - x0) < cfg.min_fraction * w or (y1 - y0) < cfg.min_fraction * h:
        return None
    if x1 - x0 >= camera.width_px and y1 - y0 >= camera.height_px:
        return None
    return Window(x0, y0, x1, y1)


def _shift_inside(lo: float, hi: float, size: int) -> tuple[int, int]:
    """[lo, hi) rounded outwards and moved (not shrunk) into [0, size); the whole range if it is wider."""
    a, b = int(math.floor(lo)), int(math.ceil(hi))
    if b - a >= size:
        return 0, size
    if a < 0:
        return 0, b - a
    if b > size:
        return size - (b - a), size
    return a, b
