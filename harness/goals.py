"""The goals the open issues set for campaign rows, and a row's verdict against them.

One job: say, for a summary row (``harness.campaign.summarise``), which goal applies and whether
it is met, so the report can show goal beside measurement instead of leaving the reader to
compare numbers across issue texts.  The goals are the issues' own (11: the core outside its
tuning; 12: any airframe, the last metre, fast cars); nothing here is tuned to a result.

API::

    goal_for(row_name) -> Goal | None
    verdict(goal, summary_row) -> list[str]      # the misses, [] = met
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

from harness.campaign import ISSUE11_ROWS, LEGACY_LANDER


@dataclass(frozen=True)
class Goal:
    """What a row must show: success share, touchdown p95, and (issue 12) the last-metre limits."""

    issue: int
    min_success: float | None = None
    max_p95_m: float | None = None
    max_descent_speed_p95_mps: float | None = None  # touchdown vertical speed, m/s down
    no_hard_off_pad: bool = False  # no contact off the pad faster than 1 m/s down

    def text(self) -> str:
        parts = []
        if self.min_success is not None:
            parts.append(f">= {100 * self.min_success:.0f} %")
        if self.max_p95_m is not None:
            parts.append(f"p95 <= {self.max_p95_m:.2f} m")
        if self.max_descent_speed_p95_mps is not None:
            parts.append(f"v_z p95 <= {self.max_descent_speed_p95_mps:.1f} m/s")
        if self.no_hard_off_pad:
            parts.append("no hard off-pad contact")
        return ", ".join(parts) or "reported"


_ISSUE11 = Goal(11, 1.0, 0.10)
_I12_PRECISE = Goal(12, 1.0, 0.10, 0.6, True)  # thesis-world, mismatch and single-tag rows
_I12_WIND = Goal(12, 0.98, None, 0.6, True)
_I12_FAST15 = Goal(12, 0.95, 0.15, 0.6, True)
_I12_REPORTED = Goal(12, None, None, 0.6, True)  # 20 m/s: "reported as measured"
_I12_EVERY_ROW = Goal(12, None, None, 0.6, True)  # rows with no other goal (the ship): "v_z p95 <= 0.6 m/s in every row"

def goal_for(row_name: str) -> Goal | None:
    """The goal of a campaign grid row ("scenario" or "scenario@lander"), None if no issue sets one."""
    sc, _, lander = str(row_name).partition("@")
    if sc in ISSUE11_ROWS:
        return None if lander == LEGACY_LANDER else _ISSUE11  # the legacy rows are the baseline
    if sc == "fast_car_15":
        return _I12_FAST15
    if sc == "fast_car_20":
        return _I12_REPORTED
    if sc == "ship":  # the heaving deck: no success / p95 goal in the issue, its last-metre limits apply
        return _I12_EVERY_ROW
    if sc.endswith("strong_wind"):  # every airframe, the Pelican's being campaign_strong_wind
        return _I12_WIND
    if sc == "thesis" or sc.endswith("_thesis") or sc.startswith(("mismatch_", "thesis_single")):
        return _I12_PRECISE
    return None


def _num(x: Any) -> float:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return math.nan
    return v


def verdict(goal: Goal, row: Mapping[str, Any]) -> list[str]:
    """What the summary row misses of ``goal`` ([] = met).  A missing figure (no touchdown) misses."""
    out = []
    if goal.min_success is not None and not _num(row.get("success_rate")) >= goal.min_success:
        out.append(f"success {100 * _num(row.get('success_rate')):.0f} %")
    if goal.max_p95_m is not None and not _num(row.get("touchdown_error_p95_m")) <= goal.max_p95_m:
        out.append(f"p95 {_num(row.get('touchdown_error_p95_m')):.3f} m")
    if goal.max_descent_speed_p95_mps is not None:
        v = _num(row.get("touchdown_descent_speed_p95_mps"))
        if not v <= goal.max_descent_speed_p95_mps:
            out.append(f"v_z p95 {v:.2f} m/s")
    if goal.no_hard_off_pad and int(row.get("hard_off_pad_contacts") or 0) > 0:
        out.append(f"{int(row.get('hard_off_pad_contacts'))} hard off-pad contacts")
    return out
