"""The report's goal table: which goal each grid row gets and the verdict against a summary row."""

from __future__ import annotations

from harness.campaign import CAMPAIGN_SCENARIOS, ISSUE11_ROWS, ISSUE12_ROWS
from harness.goals import goal_for, verdict


def test_every_issue_row_has_its_goal_and_the_baselines_none() -> None:
    for row in ISSUE11_ROWS:
        g = goal_for(row)
        assert g is not None and g.issue == 11 and g.min_success == 1.0 and g.max_p95_m == 0.10
        assert goal_for(f"{row}@lander_tuned_legacy") is None  # the before-rows are shown, not judged
    for row in ISSUE12_ROWS:
        g = goal_for(row)
        assert g is not None and g.issue == 12 and g.max_descent_speed_p95_mps == 0.6 and g.no_hard_off_pad, row
    assert goal_for("light500_strong_wind@lander_light500").min_success == 0.98
    assert goal_for("fast_car_15@lander_racer_fast").max_p95_m == 0.15
    assert goal_for("fast_car_20@lander_racer_fast").min_success is None  # reported as measured
    assert goal_for("mismatch_tilt_2deg").max_p95_m == 0.10
    assert goal_for("campaign_speed_5") is None and "campaign_speed_5" in CAMPAIGN_SCENARIOS


def test_verdict_names_each_miss_and_a_missing_figure_is_a_miss() -> None:
    g = goal_for("mismatch_mass_heavy")
    ok = {"success_rate": 1.0, "touchdown_error_p95_m": 0.08, "touchdown_descent_speed_p95_mps": 0.5, "hard_off_pad_contacts": 0}
    assert verdict(g, ok) == []
    bad = {**ok, "success_rate": 0.9, "touchdown_error_p95_m": 0.12, "touchdown_descent_speed_p95_mps": 0.7, "hard_off_pad_contacts": 2}
    assert verdict(g, bad) == ["success 90 %", "p95 0.120 m", "v_z p95 0.70 m/s", "2 hard off-pad contacts"]
    none = {"success_rate": 0.0, "touchdown_error_p95_m": None, "touchdown_descent_speed_p95_mps": None, "hard_off_pad_contacts": 0}
    assert len(verdict(g, none)) == 3
