"""scripts/bench_tracker.py: the tracker's CPU per frame, two checkouts alternating (the measuring frame only)."""

import json
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SCRIPT = REPO / "scripts" / "bench_tracker.py"


def test_compare_prints_both_trees_and_the_json_contract():
    r = subprocess.run([sys.executable, str(SCRIPT), "--quick", "--rounds", "2", "--compare", str(REPO), "--json"],
                       capture_output=True, text=True, timeout=300, cwd=REPO)
    assert r.returncode == 0, r.stderr
    res = json.loads(r.stdout.strip().splitlines()[-1])
    for tree in ("this", "compare"):
        for s in ("windowed_752", "hover_4m"):
            m = res[tree][s]
            assert 0.0 < m["p50_ms"] <= m["p99_ms"], (tree, s)  # real frames were processed
    assert set(res["paired_change_pct"]) == {"windowed_752", "hover_4m"}
    assert "| windowed_752 | this vs compare |" in r.stdout


def test_compare_refuses_a_directory_that_is_not_a_checkout(tmp_path):
    r = subprocess.run([sys.executable, str(SCRIPT), "--quick", "--compare", str(tmp_path)],
                       capture_output=True, text=True, timeout=60, cwd=REPO)
    assert r.returncode == 2 and "no vision/tracker.py" in r.stderr
