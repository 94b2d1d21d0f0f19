"""Touchdown: which surface the vehicle's feet meet (pad deck or ground) and the outcome record.

The vehicle is a point at its centre of gravity with feet ``gear_height_m``
below it (along body -z, i.e. straight down for a level vehicle).  The deck
is a flat rectangle in the pad frame M (``target.deck_m``, or the square
``deck_size_m`` centred on the pad); everything else is the ground plane z = 0.

API::

    surface_below(x, y, target_state, deck) -> (height_m, on_deck, p_on_pad_xy)
        # deck: half-size of a square (float) or (x_min, x_max, y_min, y_max) in the pad frame
    make_touchdown(t, p, v, R_e_q, target_state, on_deck) -> TouchdownResult
    TouchdownResult.to_json() -> str      # the ``TOUCHDOWN {json}`` payload
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass

import numpy as np

from sitl.target import TargetState


@dataclass(frozen=True)
class TouchdownResult:
    """Outcome of the first contact after having been airborne.

    ``error_m``: horizontal distance of the vehicle's CG from the pad centre;
    ``vz_mps``: vertical velocity relative to the surface touched (negative = descending);
    ``vh_rel_mps``: horizontal speed relative to the surface touched (the deck moves with the target);
    ``tilt_deg``: angle between body z and vertical; ``tilt_rel_deg``: between body z and the deck normal;
    ``pad_x_m, pad_y_m``: CG position in the pad frame M (x forward, y left).
    """

    t_s: float
    on_pad: bool
    surface: str  # "pad" or "ground"
    error_m: float
    vz_mps: float
    vh_rel_mps: float
    tilt_deg: float
    tilt_rel_deg: float
    pad_x_m: float
    pad_y_m: float
    p_e_m: tuple[float, float, float]
    v_e_mps: tuple[float, float, float]

    def to_json(self) -> str:
        return json.dumps(asdict(self), sort_keys=True)


DeckRect = tuple[float, float, float, float]


def deck_rect(deck: "float | DeckRect") -> DeckRect:
    """(x_min, x_max, y_min, y_max) from a square's half-size or a rectangle."""
    if isinstance(deck, (int, float)):
        h = float(deck)
        return (-h, h, -h, h)
    return (float(deck[0]), float(deck[1]), float(deck[2]), float(deck[3]))


def surface_below(x: float, y: float, ts: TargetState, deck: "float | DeckRect") -> tuple[float, bool, tuple[float, float]]:
    """Height of the surface under (x, y) and whether it is the deck; (x, y) in pad frame M.

    The deck plane through the pad centre with normal R_e_m[:, 2] gives the
    height at (x, y); outside the square it is the ground (z = 0).
    """
    R = ts.R_e_m
    c = ts.pad_p_e_m
    dx, dy = x - c[0], y - c[1]
    # pad-frame coordinates of the point projected vertically onto the deck plane
    n = R[:, 2]
    if n[2] < 0.2:  # deck near vertical: treat as absent
        return 0.0, False, (math.nan, math.nan)
    dz = -(n[0] * dx + n[1] * dy) / n[2]
    d = np.array([dx, dy, dz])
    mx = float(R[:, 0] @ d)
    my = float(R[:, 1] @ d)
    x0, x1, y0, y1 = deck if isinstance(deck, tuple) else deck_rect(deck)
    if x0 <= mx <= x1 and y0 <= my <= y1:
        return float(c[2] + dz), True, (mx, my)
    return 0.0, False, (mx, my)


def make_touchdown(t_s: float, p_e_m: np.ndarray, v_e_mps: np.ndarray, R_e_q: np.ndarray,
                   ts: TargetState, on_deck: bool, pad_xy: tuple[float, float]) -> TouchdownResult:
    v_surf = ts.pad_v_e_mps if on_deck else np.zeros(3)
    v_rel = np.asarray(v_e_mps, dtype=float) - v_surf
    zq = R_e_q[:, 2]
    tilt = math.degrees(math.acos(min(max(float(zq[2]), -1.0), 1.0)))
    n = ts.R_e_m[:, 2] if on_deck else np.array([0.0, 0.0, 1.0])
    tilt_rel = math.degrees(math.acos(min(max(float(zq @ n), -1.0), 1.0)))
    err = float(math.hypot(p_e_m[0] - ts.pad_p_e_m[0], p_e_m[1] - ts.pad_p_e_m[1]))
    if not on_deck:  # pad-frame position even off the deck (how far it missed, which way)
        d = np.asarray(p_e_m, dtype=float) - ts.pad_p_e_m
        pad_xy = (float(ts.R_e_m[:, 0] @ d), float(ts.R_e_m[:, 1] @ d))
    return TouchdownResult(
        t_s=float(t_s),
        on_pad=bool(on_deck),
        surface="pad" if on_deck else "ground",
        error_m=err,
        vz_mps=float(v_rel[2]),
        vh_rel_mps=float(math.hypot(v_rel[0], v_rel[1])),
        tilt_deg=tilt,
        tilt_rel_deg=tilt_rel,
        pad_x_m=float(pad_xy[0]),
        pad_y_m=float(pad_xy[1]),
        p_e_m=tuple(float(c) for c in p_e_m),  # type: ignore[arg-type]
        v_e_mps=tuple(float(c) for c in v_e_mps),  # type: ignore[arg-type]
    )
