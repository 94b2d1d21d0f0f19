"""The ``hfov_deg`` shorthand of ``config/cameras`` files, shared by sitl's renderer and vision.

sitl and vision may not import each other (DESIGN.md); both read the same camera files,
so the rule lives here beside the loader.
"""

from __future__ import annotations

import math

from config.loader import ConfigError


def focal_from_fov(data: dict, source: str) -> dict:
    """Optional ``hfov_deg`` (horizontal field of view) instead of ``fx_px`` / ``fy_px``.

    Pinhole: fx = (W / 2) / tan(hfov / 2); fisheye (equidistant): fx = (W / 2) / (hfov / 2).
    ``cx_px`` / ``cy_px`` default to the image centre ((W - 1) / 2, OpenCV pixel centres).
    One rule for sitl's renderer and vision's model: both read ``config/cameras`` files.
    """
    if "hfov_deg" not in data:
        return data
    d = dict(data)
    hfov = d.pop("hfov_deg")
    if isinstance(hfov, bool) or not isinstance(hfov, (int, float)) or not 1.0 <= hfov <= 240.0:
        raise ConfigError(source, "hfov_deg", f"expected a number in [1, 240] deg, got {hfov!r}")
    if "fx_px" in d or "fy_px" in d:
        raise ConfigError(source, "hfov_deg", "give either hfov_deg or fx_px/fy_px, not both")
    w = d.get("width_px", 752)
    h = d.get("height_px", 480)
    if not isinstance(w, int) or not isinstance(h, int) or w <= 0 or h <= 0:
        raise ConfigError(source, "width_px", "expected positive integers width_px / height_px with hfov_deg")
    half = math.radians(float(hfov)) / 2.0
    if d.get("model", "pinhole") == "fisheye":
        f = (w / 2.0) / half
    else:
        if hfov >= 179.0:
            raise ConfigError(source, "hfov_deg", "a pinhole camera needs hfov_deg < 179 (use model: fisheye)")
        f = (w / 2.0) / math.tan(half)
    d["fx_px"] = d["fy_px"] = f
    d.setdefault("cx_px", (w - 1) / 2.0)
    d.setdefault("cy_px", (h - 1) / 2.0)
    return d
