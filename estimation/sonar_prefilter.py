"""The naive sonar pre-filter of thesis 2.3.1 (sonar model 2.25).

Sonar readings are bias free but often faulty: missed pings (no echo),
readings pinned at the range limits, electrical spikes, and false *short*
readings from rotor down-wash or an echo off something below.  A reading is
accepted when it is:

1. present (``distance_m`` not ``None``) and finite;
2. strictly inside the sensor's range (a reading at max range is a no-echo
   sentinel on most sonars);
3. consistent with the reference height: within ``jump_tol_m`` plus what
   ``max_rate_mps`` allows since the reference.  The reference is the last
   accepted reading while fresh (``ref_timeout_s``), else the caller's
   ``expected_m`` (the height filter's prediction), else none (accept).

A reading that fails 3 is held as a *candidate* level; ``confirm_count``
consecutive readings consistent with each other accept the new level — a
real step (flying onto a raised deck) is taken after a few samples, a spike
or a short burst of down-wash echoes never is.

API summary
-----------
- ``SonarPrefilterConfig`` (frozen).
- ``SonarPrefilterState`` (frozen) and the pure step
  ``sonar_prefilter_step(state, sample, expected_m, cfg) -> (state, SonarVerdict)``.
- ``SonarPrefilter(cfg)`` with ``check(sample, expected_m=None) -> SonarVerdict``
  and counters ``rejected`` (dict reason -> count), ``accepted``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from config.loader import param
from estimation.measurements import RangeSample


@dataclass(frozen=True)
class SonarPrefilterConfig:
    jump_tol_m: float = param(0.3, min=0.0, max=10.0, unit="m", doc="step accepted without confirmation")
    max_rate_mps: float = param(3.0, min=0.0, max=50.0, unit="m/s", doc="fastest plausible height change")
    confirm_count: int = param(4, min=1, max=100, doc="consistent readings that confirm a new level")
    ref_timeout_s: float = param(1.0, min=0.0, max=60.0, unit="s", doc="last accepted reading stays a reference this long")
    range_margin_m: float = param(0.02, min=0.0, max=1.0, unit="m", doc="readings this close to a limit are refused")


@dataclass(frozen=True)
class SonarPrefilterState:
    t_ref_s: float | None = None
    ref_m: float | None = None
    cand_t_s: float | None = None
    cand_m: float | None = None
    cand_n: int = 0


@dataclass(frozen=True)
class SonarVerdict:
    accepted: bool
    reason: str  # ok | no_echo | out_of_range | jump | short | confirmed
    distance_m: float | None


def sonar_prefilter_step(
    state: SonarPrefilterState,
    sample: RangeSample,
    expected_m: float | None,
    cfg: SonarPrefilterConfig,
) -> tuple[SonarPrefilterState, SonarVerdict]:
    """Pure form of the pre-filter; returns the new state and the verdict."""
    d = sample.distance_m
    t = float(sample.t_s)
    if d is None:
        return state, SonarVerdict(False, "no_echo", None)
    d = float(d)
    if not math.isfinite(d) or d <= sample.min_m + cfg.range_margin_m or d >= sample.max_m - cfg.range_margin_m:
        return state, SonarVerdict(False, "out_of_range", d)

    ref, t_ref = None, None
    if state.ref_m is not None and state.t_ref_s is not None and t - state.t_ref_s <= cfg.ref_timeout_s:
        ref, t_ref = state.ref_m, state.t_ref_s
    elif expected_m is not None and math.isfinite(expected_m):
        ref, t_ref = float(expected_m), t
    if ref is None:
        return SonarPrefilterState(t, d), SonarVerdict(True, "ok", d)

    allowed = cfg.jump_tol_m + cfg.max_rate_mps * max(0.0, t - t_ref)
    if abs(d - ref) <= allowed:
        return SonarPrefilterState(t, d), SonarVerdict(True, "ok", d)

    # Inconsistent with the reference: build up (or restart) a candidate level.
    if (
        state.cand_m is not None
        and state.cand_t_s is not None
        and abs(d - state.cand_m) <= cfg.jump_tol_m + cfg.max_rate_mps * max(0.0, t - state.cand_t_s)
    ):
        n = state.cand_n + 1
    else:
        n = 1
    if n >= cfg.confirm_count:
        return SonarPrefilterState(t, d), SonarVerdict(True, "confirmed", d)
    new_state = replace(state, cand_t_s=t, cand_m=d, cand_n=n)
    return new_state, SonarVerdict(False, "short" if d < ref else "jump", d)


class SonarPrefilter:
    """Stateful wrapper of :func:`sonar_prefilter_step` with rejection counters."""

    def __init__(self, cfg: SonarPrefilterConfig | None = None) -> None:
        self.cfg = cfg or SonarPrefilterConfig()
        self.state = SonarPrefilterState()
        self.accepted = 0
        self.rejected: dict[str, int] = {}

    def check(self, sample: RangeSample, expected_m: float | None = None) -> SonarVerdict:
        self.state, verdict = sonar_prefilter_step(self.state, sample, expected_m, self.cfg)
        if verdict.accepted:
            self.accepted += 1
        else:
            self.rejected[verdict.reason] = self.rejected.get(verdict.reason, 0) + 1
        return verdict
