"""Camera and pad configuration for the rendered downward camera (thesis 4.2, 4.3.1).

Both files live in ``config/cameras/*.yaml`` and ``config/pads/*.yaml``.  The
vision side reads the *same* camera files (only the intrinsic / extrinsic
keys, with its own small dataclasses, because ``sitl`` and ``vision`` may not
import each other).  The keys shared with vision are:

``model`` (pinhole | fisheye), ``width_px``, ``height_px``, ``fx_px``,
``fy_px``, ``cx_px``, ``cy_px``, ``dist`` (OpenCV order: pinhole
``[k1, k2, p1, p2, k3]`` (4.6)-(4.7); fisheye ``[k1, k2, k3, k4]``),
``R_q_c`` (row-major 3x3, thesis R_C^Q of (4.12)) and ``t_q_c_m``.
Everything in ``sensor`` is the renderer's alone.
"""

from __future__ import annotations

import dataclasses

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np

from config.camera_fov import focal_from_fov
from config.loader import from_dict, load_yaml, param, resolve

# (4.12): camera x right -> body -y, camera y down -> body -x, optical axis -> body -z.
R_Q_C_THESIS = (0.0, -1.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, -1.0)
T_Q_C_THESIS = (0.06, 0.0, -0.09)


@dataclass(frozen=True)
class SensorConfig:
    """Photometric and timing behaviour of the simulated sensor (renderer only)."""

    exposure_s: float = param(0.002, min=0.0, max=0.1, unit="s", doc="shutter open time; drives motion blur (4.2.1)")
    gain: float = param(1.0, min=0.05, max=10.0, doc="brightness multiplier on scene reflectance")
    gain_jitter: float = param(0.05, min=0.0, max=1.0, doc="per-frame relative std of the gain (auto-exposure hunting)")
    black_level: float = param(8.0, min=0.0, max=128.0, unit="DN", doc="added offset")
    noise_std_dn: float = param(2.0, min=0.0, max=50.0, unit="DN", doc="Gaussian read+shot noise std")
    delay_s: float = param(0.030, min=0.0, max=1.0, unit="s", doc="fixed capture-to-delivery delay (Delta t_camera, 4.13)")
    delay_jitter_s: float = param(0.005, min=0.0, max=0.5, unit="s", doc="std of the delivery delay jitter")
    ground_texel_m: float = param(0.05, min=0.005, max=1.0, unit="m", doc="ground texture resolution")
    ground_clutter: int = param(400, min=0, max=20000, doc="number of clutter shapes on the ground tile")
    sky_dn: float = param(180.0, min=0.0, max=255.0, unit="DN", doc="value of rays that miss the ground texture")
    max_fov_deg: float = param(190.0, min=10.0, max=240.0, unit="deg", doc="fisheye image circle (rays beyond are black)")


@dataclass(frozen=True)
class CameraConfig:
    name: str = "camera"
    model: Literal["pinhole", "fisheye"] = "pinhole"
    width_px: int = param(752, min=16, max=8192, unit="px")
    height_px: int = param(480, min=16, max=8192, unit="px")
    fx_px: float = param(430.0, min=1.0, unit="px")
    fy_px: float = param(430.0, min=1.0, unit="px")
    cx_px: float = param(375.5, unit="px", doc="optical centre, OpenCV pixel-centre convention")
    cy_px: float = param(239.5, unit="px")
    dist: tuple[float, ...] = ()
    rate_hz: float = param(20.0, min=0.1, max=1000.0, unit="Hz")
    R_q_c: tuple[float, ...] = R_Q_C_THESIS
    t_q_c_m: tuple[float, float, float] = T_Q_C_THESIS
    sensor: SensorConfig = field(default_factory=SensorConfig)

    def __post_init__(self) -> None:
        n = len(self.dist)
        if self.model == "pinhole" and n not in (0, 4, 5, 8):
            raise ValueError(f"dist: pinhole expects 0, 4, 5 or 8 coefficients, got {n}")
        if self.model == "fisheye" and n not in (0, 4):
            raise ValueError(f"dist: fisheye expects 0 or 4 coefficients, got {n}")
        if len(self.R_q_c) != 9:
            raise ValueError(f"R_q_c: expected 9 numbers (row-major 3x3), got {len(self.R_q_c)}")
        R = np.asarray(self.R_q_c, dtype=float).reshape(3, 3)
        if not np.allclose(R @ R.T, np.eye(3), atol=1e-6) or abs(np.linalg.det(R) - 1.0) > 1e-6:
            raise ValueError("R_q_c: not a proper rotation matrix (orthonormal, det +1)")

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx_px, 0.0, self.cx_px], [0.0, self.fy_px, self.cy_px], [0.0, 0.0, 1.0]])

    @property
    def dist_array(self) -> np.ndarray:
        n = 4 if self.model == "fisheye" else 5
        d = np.zeros(max(n, len(self.dist)))
        d[: len(self.dist)] = self.dist
        return d

    @property
    def R_q_c_matrix(self) -> np.ndarray:
        return np.asarray(self.R_q_c, dtype=float).reshape(3, 3)


@dataclass(frozen=True)
class TagConfig:
    """One tag on the pad. ``size_m`` is the outer edge of the black border (AprilTag convention).

    Placement in the pad frame M (x forward, y left, z up): centre (``x_m``, ``y_m``)
    on the deck plane z = 0, ``yaw_deg`` about M's z axis.  At yaw 0 the top
    edge of the printed (official) tag image points along +x_M and its right
    edge along -y_M.
    """

    id: int = param(0, min=0, max=586)
    size_m: float = param(0.2, min=0.005, max=10.0, unit="m")
    x_m: float = param(0.0, unit="m")
    y_m: float = param(0.0, unit="m")
    yaw_deg: float = param(0.0, min=-360.0, max=360.0, unit="deg")


@dataclass(frozen=True)
class PadConfig:
    name: str = "pad"
    family: Literal["tag36h11"] = "tag36h11"
    tags: tuple[TagConfig, ...] = (TagConfig(),)
    # deck rectangle in M: x_min, x_max, y_min, y_max (white-ish surface carrying the tags)
    deck_m: tuple[float, float, float, float] = (-0.3, 0.3, -0.3, 0.3)
    deck_albedo: float = param(0.9, min=0.0, max=1.0)
    texel_m: float = param(0.001, min=0.0002, max=0.05, unit="m", doc="pad texture resolution")
    # only a world with an impostor (with_decoy(..., same_ids=True)) prints an id twice
    allow_duplicate_ids: bool = False

    def __post_init__(self) -> None:
        if not self.tags:
            raise ValueError("tags: at least one tag is required")
        ids = [t.id for t in self.tags]
        if len(set(ids)) != len(ids) and not self.allow_duplicate_ids:
            raise ValueError(f"tags: duplicate tag ids {ids}")
        x0, x1, y0, y1 = self.deck_m
        if not (x1 > x0 and y1 > y0):
            raise ValueError("deck_m: expected x_min < x_max and y_min < y_max")
        for t in self.tags:
            hw = t.size_m * 10.0 / 16.0  # half edge including the 1-cell white border (8 -> 10 cells)
            c, s = abs(math.cos(math.radians(t.yaw_deg))), abs(math.sin(math.radians(t.yaw_deg)))
            e = hw * (c + s)
            if t.x_m - e < x0 - 1e-9 or t.x_m + e > x1 + 1e-9 or t.y_m - e < y0 - 1e-9 or t.y_m + e > y1 + 1e-9:
                raise ValueError(f"tags: tag {t.id} (with its white border) does not fit on deck_m")


def with_decoy(pad: PadConfig, decoy: PadConfig, offset_m: tuple[float, float], same_ids: bool = False) -> PadConfig:
    """``pad`` and a second pad ``decoy`` on one deck plane: ``decoy``'s tags moved by ``offset_m``
    (x, y in ``pad``'s frame M), the deck the rectangle around both (``pad``'s albedo and texel).
    Tag ids must differ (a decoy carries ids the real layout lacks); ValueError otherwise.  With
    ``same_ids`` the decoy is an impostor: it must repeat at least one of ``pad``'s ids (printed at
    another size or place, what the companion has to reject); ValueError if it repeats none."""
    dx, dy = offset_m
    clash = {t.id for t in pad.tags} & {t.id for t in decoy.tags}
    if clash and not same_ids:
        raise ValueError(f"decoy pad {decoy.name!r} repeats tag ids {sorted(clash)} of pad {pad.name!r}")
    if same_ids and not clash:
        raise ValueError(f"impostor pad {decoy.name!r} repeats none of pad {pad.name!r}'s tag ids")
    moved = tuple(dataclasses.replace(t, x_m=t.x_m + dx, y_m=t.y_m + dy) for t in decoy.tags)
    a, b = pad.deck_m, decoy.deck_m
    deck = (min(a[0], b[0] + dx), max(a[1], b[1] + dx), min(a[2], b[2] + dy), max(a[3], b[3] + dy))
    return dataclasses.replace(pad, name=f"{pad.name}+{decoy.name}", tags=pad.tags + moved, deck_m=deck,
                               allow_duplicate_ids=bool(clash))


def load_camera_config(name_or_path: str | Path) -> CameraConfig:
    """``config/cameras/<name>.yaml`` (or a path) -> CameraConfig; ConfigError on any problem."""
    path = resolve(name_or_path, "cameras")
    return from_dict(CameraConfig, focal_from_fov(load_yaml(path), str(path)), source=str(path))


def load_pad_config(name_or_path: str | Path) -> PadConfig:
    """``config/pads/<name>.yaml`` (or a path) -> PadConfig; ConfigError on any problem."""
    path = resolve(name_or_path, "pads")
    return from_dict(PadConfig, load_yaml(path), source=str(path))


__all__ = [
    "CameraConfig",
    "ConfigError",
    "PadConfig",
    "SensorConfig",
    "TagConfig",
    "load_camera_config",
    "load_pad_config",
]
