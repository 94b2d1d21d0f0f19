"""Campaign --modes (issue 15): precland flying vs. the autopilots' own precland fed by precland, side by side."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from harness.campaign import MODE_SUMMARY_KEYS, RunSpec, modes_table_md, summarise_modes

ROOT = Path(__file__).resolve().parents[1]


def test_pilot_keys_and_rows_are_what_they_were_before_modes() -> None:
    s = RunSpec("thesis", 3)
    assert s.key == "thesis|3|synthetic|50.0|px4|lander_tuned"  # resumes pre-modes runs.jsonl files
    assert RunSpec("thesis", 3, mode="px4_precland").key.endswith("|px4_precland")


def test_summarise_modes_one_row_per_scenario_and_mode() -> None:
    rows = [
        {"scenario": "a", "mode": "pilot", "success": True, "outcome": "landed_on_pad", "touchdown_error_m": 0.1},
        {"scenario": "a", "success": True, "outcome": "landed_on_pad", "touchdown_error_m": 0.3},  # pilot: no key
        {"scenario": "a", "mode": "px4_precland", "success": False, "outcome": "landed_off_pad", "touchdown_error_m": 9.0,
         "reason": "touchdown on the ground, 9 m from the pad centre"},
    ]
    out = summarise_modes(rows, ["a"], ["pilot", "px4_precland", "ardupilot_plnd"])
    assert [(r["scenario"], r["mode"], r["runs"]) for r in out] == [("a", "pilot", 2), ("a", "px4_precland", 1)]
    assert all(tuple(r)[:len(MODE_SUMMARY_KEYS)] == MODE_SUMMARY_KEYS for r in out)
    assert out[0]["success_rate"] == 1.0 and out[1]["success_rate"] == 0.0
    assert out[1]["touchdown_error_p50_m"] == 9.0
    md = modes_table_md(out, ["a"], ["pilot", "px4_precland", "ardupilot_plnd"])
    assert "| a | 100% of 2 (0.20 / 0.29 m) | 0% of 1 (9.00 / 9.00 m) | - |" in md


@pytest.mark.timeout(900)
def test_cli_modes_writes_the_summary_rows(tmp_path: Path) -> None:
    out = tmp_path / "modes"
    r = subprocess.run([sys.executable, str(ROOT / "scripts" / "campaign.py"), "--scenarios", "stationary", "--modes",
                        "pilot,px4_precland,ardupilot_plnd", "--seeds", "1", "--vision", "synthetic", "--out", str(out),
                        "--workers", "1", "--no-progress", "--max-sim-s", "60", "--nice", "0"], cwd=ROOT, capture_output=True, text=True,
                       timeout=900)
    assert r.returncode == 0, r.stdout + r.stderr
    rows = json.loads((out / "summary.json").read_text())
    assert [(x["scenario"], x["mode"]) for x in rows] == [("stationary", m) for m in ("pilot", "px4_precland", "ardupilot_plnd")]
    for x in rows:
        assert set(MODE_SUMMARY_KEYS) <= set(x) and x["runs"] == 1
        assert x["success_rate"] == 1.0, x  # a stationary pad: every mode lands on it
    assert "| stationary | 100% of 1 (" in (out / "summary.md").read_text()
    runs = [json.loads(ln) for ln in (out / "runs.jsonl").read_text().splitlines()]
    assert {x.get("mode", "pilot") for x in runs} == {"pilot", "px4_precland", "ardupilot_plnd"}
    assert "LANDING_TARGET" in next(x["reason"] for x in runs if x.get("mode") == "ardupilot_plnd")


def test_cli_refuses_an_unknown_mode(tmp_path: Path) -> None:
    r = subprocess.run([sys.executable, str(ROOT / "scripts" / "campaign.py"), "--scenarios", "stationary", "--modes",
                        "pilot,autopilot", "--seeds", "1", "--out", str(tmp_path)], cwd=ROOT, capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 2 and "--modes" in r.stderr
