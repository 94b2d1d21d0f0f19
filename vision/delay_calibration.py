"""Calibrate the fixed camera delay Delta t_camera of (4.13) from a "rotate over the pad" test.

The thesis (4.2.3) holds the vehicle over the target, rolls / pitches it
sinusoidally without translating, and hand-tunes Delta t_camera until the
attitude-compensated relative position stays put.  This does the same
search automatically: for each candidate delay, compensate every
camera-frame pad measurement with the attitude at (stamp - delay) (2.26),
and score the horizontal spread of P_r; the delay with the least spread
wins (refined by a parabola through the best three candidates).

Pure function of the measurements and an attitude lookup (e.g.
``AttitudeHistory.at``): no clock, no IO.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np
from scipy.spatial.transform import Rotation

from .compensation import R_q0_q


@dataclass(frozen=True, eq=False)
class DelayEstimate:
    delay_s: float  # best Delta t_camera
    spread_m: float  # rms horizontal deviation of P_r from its mean at that delay
    candidates_s: np.ndarray
    spreads_m: np.ndarray  # score per candidate (nan where too few attitudes were available)
    n_used: int


def estimate_fixed_delay(
    stamps_s: Sequence[float],
    t_c_m_m: Sequence[np.ndarray],
    attitude_at: Callable[[float], Rotation | None],
    R_q_c: np.ndarray,
    p_q_c_m: np.ndarray,
    candidates_s: np.ndarray | None = None,
    min_fraction: float = 0.8,
) -> DelayEstimate:
    """Best fixed delay between frame stamps and true capture (t_capture = stamp - delay).

    ``stamps_s``: each measurement's time before the fixed delay is removed (arrival time minus
    the measured detection time, 4.13); ``t_c_m_m``: the pad centre in the camera frame for
    that frame.  A candidate is scored only if the attitude is known for at least
    ``min_fraction`` of the frames.
    """
    t = np.asarray(stamps_s, float)
    p_c = np.asarray(t_c_m_m, float).reshape(-1, 3)
    if len(t) != len(p_c) or len(t) < 5:
        raise ValueError("estimate_fixed_delay: need at least 5 measurements, one stamp each")
    cand = np.arange(0.0, 0.2001, 0.002) if candidates_s is None else np.asarray(candidates_s, float)
    Rqc = np.asarray(R_q_c, float)
    lever = np.asarray(p_q_c_m, float)
    p_q = p_c @ Rqc.T + lever  # pad centre in the body frame, independent of the delay
    spreads = np.full(len(cand), np.nan)
    used = np.zeros(len(cand), int)
    for i, d in enumerate(cand):
        pts = []
        for tk, pk in zip(t, p_q):
            R = attitude_at(float(tk - d))
            if R is not None:
                pts.append(R_q0_q(R) @ pk)  # (2.26)
        if len(pts) < max(5, min_fraction * len(t)):
            continue
        xy = np.asarray(pts)[:, :2]
        spreads[i] = float(np.sqrt(np.mean(np.sum((xy - xy.mean(axis=0)) ** 2, axis=1))))
        used[i] = len(pts)
    if not np.any(np.isfinite(spreads)):
        raise ValueError("estimate_fixed_delay: no candidate delay had the attitude for enough frames")
    k = int(np.nanargmin(spreads))
    best = float(cand[k])
    if 0 < k < len(cand) - 1 and np.isfinite(spreads[k - 1]) and np.isfinite(spreads[k + 1]):
        y0, y1, y2 = spreads[k - 1], spreads[k], spreads[k + 1]
        den = y0 - 2 * y1 + y2
        if den > 0:
            step = cand[k + 1] - cand[k]
            best = float(cand[k] + 0.5 * step * (y0 - y2) / den)
    return DelayEstimate(delay_s=best, spread_m=float(spreads[k]), candidates_s=cand, spreads_m=spreads,
                         n_used=int(used[k]))
