"""Scores of one lockstep landing that need a signal, not a sample: tilt chatter and the blind stretch.

Pure functions over the recorder's arrays (harness/fly.py), so a test can feed them a made-up signal.

- :func:`tilt_band_rms_deg`: RMS of the tilt command's 1-5 Hz band (issue 12, "no chatter"). The
  roll and pitch commands are resampled onto a uniform grid at the control rate, band-passed
  (2nd-order Butterworth, zero phase) and the RMS of the band's magnitude sqrt(roll^2 + pitch^2)
  is taken over the samples of the phase asked for (DESCENT), stretch by stretch (a short
  stretch, < 2 s, cannot hold a 1 Hz period and is skipped). Slow manoeuvring (< 1 Hz) and the
  control rate's own quantisation (> 5 Hz) are not chatter.
- :func:`blind_stretch`: how long the vehicle flew without a pad fix before it touched down, and how
  far the relative estimate drifted from the truth meanwhile.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

MIN_STRETCH_S = 2.0


def contiguous_stretches(mask: np.ndarray) -> list[slice]:
    """The runs of consecutive True samples of ``mask``, as slices in sample order."""
    idx = np.flatnonzero(mask)
    if idx.size == 0:
        return []
    breaks = np.flatnonzero(np.diff(idx) > 1)
    starts = np.r_[0, breaks + 1]
    ends = np.r_[breaks + 1, idx.size]
    return [slice(int(idx[a]), int(idx[b - 1]) + 1) for a, b in zip(starts, ends)]


def tilt_band_rms_deg(t_s: Sequence[float], roll_rad: Sequence[float], pitch_rad: Sequence[float],
                      mask: Sequence[bool], lo_hz: float = 1.0, hi_hz: float = 5.0) -> float:
    """RMS (deg) of the [lo_hz, hi_hz] band of the tilt command over the samples where ``mask``; nan if none."""
    from scipy.signal import butter, sosfiltfilt

    t = np.asarray(t_s, dtype=float)
    r = np.asarray(roll_rad, dtype=float)
    p = np.asarray(pitch_rad, dtype=float)
    m = np.asarray(mask, dtype=bool) & np.isfinite(r) & np.isfinite(p)
    sq, n = 0.0, 0
    for sl in contiguous_stretches(m):
        ts = t[sl]
        if ts.size < 8 or ts[-1] - ts[0] < MIN_STRETCH_S:
            continue
        fs = 1.0 / float(np.median(np.diff(ts)))
        if not (math.isfinite(fs) and fs > 2.2 * hi_hz):
            continue
        grid = np.arange(ts[0], ts[-1], 1.0 / fs)
        sos = butter(2, [lo_hz, hi_hz], btype="bandpass", fs=fs, output="sos")
        rb = sosfiltfilt(sos, np.interp(grid, ts, r[sl]))
        pb = sosfiltfilt(sos, np.interp(grid, ts, p[sl]))
        sq += float(np.sum(rb * rb + pb * pb))
        n += grid.size
    return math.degrees(math.sqrt(sq / n)) if n else float("nan")


def blind_stretch(t_touch_s: float | None, t_last_fix_s: float | None, est_err_at_fix_m: Sequence[float],
                  est_err_at_touch_m: Sequence[float]) -> tuple[float, float]:
    """(blind time s, drift m): time from the last pad fix to touchdown, and how far the relative
    estimate's horizontal error vector (estimate minus truth) moved over it; (nan, nan) without a
    touchdown or a fix.  The vector, not its length: an error swinging from +5 cm to -5 cm drifted 10 cm."""
    if t_touch_s is None or t_last_fix_s is None or not (math.isfinite(t_touch_s) and math.isfinite(t_last_fix_s)):
        return float("nan"), float("nan")
    a = np.asarray(est_err_at_fix_m, dtype=float)[:2]
    b = np.asarray(est_err_at_touch_m, dtype=float)[:2]
    drift = float(np.hypot(*(b - a))) if np.isfinite(a).all() and np.isfinite(b).all() else float("nan")
    return max(0.0, float(t_touch_s - t_last_fix_s)), drift


__all__ = ["contiguous_stretches", "tilt_band_rms_deg", "blind_stretch"]
