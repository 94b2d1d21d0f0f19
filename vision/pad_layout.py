"""Pad layouts: which tags sit where on the landing pad (``config/pads/*.yaml``).

Pad frame M: origin at the landing point, x forward, y left, z up (deck
normal).  A tag's ``size_m`` is the outer edge of its black border.  At
``yaw_deg`` 0 the top edge of the printed tag points along +x_M and its right
edge along -y_M.  The tag's own frame T is the one SOLVEPNP_IPPE_SQUARE uses:
x right, y up (as printed), z out of the tag (= z_M).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from config.loader import ConfigError, from_dict, load_yaml, param, resolve

# keys of the same file that only the renderer uses
_RENDER_ONLY_KEYS = ("deck_m", "deck_albedo", "texel_m")


@dataclass(frozen=True)
class TagSpec:
    id: int = param(0, min=0, max=586)
    size_m: float = param(0.2, min=0.005, max=10.0, unit="m")
    x_m: float = param(0.0, unit="m")
    y_m: float = param(0.0, unit="m")
    yaw_deg: float = param(0.0, min=-360.0, max=360.0, unit="deg")


@dataclass(frozen=True)
class PadLayout:
    name: str = "pad"
    family: Literal["tag36h11"] = "tag36h11"
    tags: tuple[TagSpec, ...] = (TagSpec(),)

    def __post_init__(self) -> None:
        if not self.tags:
            raise ValueError("tags: at least one tag is required")
        ids = [t.id for t in self.tags]
        if len(set(ids)) != len(ids):
            raise ValueError(f"tags: duplicate tag ids {ids}")

    def tag(self, tag_id: int) -> TagSpec | None:
        for t in self.tags:
            if t.id == tag_id:
                return t
        return None

    @property
    def ids(self) -> frozenset[int]:
        return frozenset(t.id for t in self.tags)

    def extent_m(self) -> float:
        """Diameter of the circle around the origin holding every tag (for window sizing)."""
        return 2.0 * max(math.hypot(t.x_m, t.y_m) + t.size_m * 0.7072 for t in self.tags)


# IPPE_SQUARE order in the tag frame T (x right, y up): top-left, top-right, bottom-right, bottom-left
def tag_corners_t(size_m: float) -> np.ndarray:
    h = size_m / 2.0
    return np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])


def R_m_t(tag: TagSpec) -> np.ndarray:
    """Rotation tag frame T -> pad frame M: at yaw 0, x_T -> -y_M, y_T -> +x_M, z_T -> z_M."""
    return _R_m_t(tag).copy()


@functools.lru_cache(maxsize=256)
def _R_m_t(tag: TagSpec) -> np.ndarray:  # per frame in the pose solve: built once per tag
    base = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    c, s = math.cos(math.radians(tag.yaw_deg)), math.sin(math.radians(tag.yaw_deg))
    Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return Rz @ base


@functools.lru_cache(maxsize=256)
def _corners_m(tag: TagSpec) -> np.ndarray:
    return tag_corners_t(tag.size_m) @ _R_m_t(tag).T + np.array([tag.x_m, tag.y_m, 0.0])


def tag_corners_m(tag: TagSpec) -> np.ndarray:
    """The tag's 4 corners (IPPE_SQUARE order) in the pad frame M, (4, 3)."""
    return _corners_m(tag).copy()


def load_pad_layout(name_or_path: str | Path) -> PadLayout:
    """``config/pads/<name>.yaml`` (or a path) -> PadLayout; ConfigError naming file and key."""
    path = resolve(name_or_path, "pads")
    data = load_yaml(path)
    data = {k: v for k, v in data.items() if k not in _RENDER_ONLY_KEYS}
    return from_dict(PadLayout, data, source=str(path))


__all__ = ["ConfigError", "PadLayout", "TagSpec", "R_m_t", "load_pad_layout", "tag_corners_m", "tag_corners_t"]
