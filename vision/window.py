"""Image windowing (4.2.2): a region of interest around the reprojected predicted pad centre.

(4.10)-(4.11): w_UL = P_image - half, w_BR = P_image + half, clamped to the
image; if clamping shrinks either side below ``min_fraction`` (85 % in the
thesis) the whole frame is processed instead.  Optionally the window shrinks
with range, to ``margin`` times the pad's predicted image size (never below
``min_size_px``): at 20 m a 376x240 window is mostly clutter.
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
    min_fraction: float = param(0.85, min=0.0, max=1.0, doc="clamped side below this fraction -> full frame")
    adaptive: bool = True
    margin: float = param(2.0, min=1.0, max=20.0, doc="adaptive window = margin x predicted pad image size")
    min_size_px: int = param(96, min=16, max=4096, unit="px")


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
    camera: CameraModel, p_c_m: np.ndarray | None, cfg: WindowConfig, pad_extent_m: float = 0.0
) -> Window | None:
    """The window for a predicted pad centre ``p_c_m`` in C, or None (= process the full frame)."""
    if p_c_m is None:
        return None
    p = np.asarray(p_c_m, float).reshape(3)
    if not np.all(np.isfinite(p)) or (camera.model == "pinhole" and p[2] <= 1e-3):
        return None
    uv = camera.project(p.reshape(1, 3))[0]  # (4.3)-(4.9)
    if not np.all(np.isfinite(uv)):
        return None
    w, h = float(cfg.width_px), float(cfg.height_px)
    if cfg.adaptive and pad_extent_m > 0.0:
        rng_m = float(np.linalg.norm(p))
        scale = camera.pixels_per_normalized_unit(*(p[:2] / p[2])) if p[2] > 1e-3 else camera.fx_px
        size = cfg.margin * pad_extent_m * scale / max(rng_m, 1e-3)
        side = max(float(cfg.min_size_px), size)
        w, h = min(w, side), min(h, side)
    ideal_x0, ideal_y0 = uv[0] - w / 2.0, uv[1] - h / 2.0  # (4.10)
    ideal_x1, ideal_y1 = uv[0] + w / 2.0, uv[1] + h / 2.0  # (4.11)
    x0 = max(0, int(math.floor(ideal_x0)))
    y0 = max(0, int(math.floor(ideal_y0)))
    x1 = min(camera.width_px, int(math.ceil(ideal_x1)))
    y1 = min(camera.height_px, int(math.ceil(ideal_y1)))
    if (x1 - x0) < cfg.min_fraction * w or (y1 - y0) < cfg.min_fraction * h:
        return None
    if x1 - x0 >= camera.width_px and y1 - y0 >= camera.height_px:
        return None
    return Window(x0, y0, x1, y1)
