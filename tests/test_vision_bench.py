"""scripts/bench_vision.py --quick --json runs and ends with the one JSON line others script against."""

import json
import subprocess
import sys
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "bench_vision.py"
KEYS = {"windowed_752_fps", "windowed_752_p99_ms", "full_1280_fps", "baseline_opencv_full_752_fps",
        "horiz_err_p95_pct", "horiz_err_p95_pct_latest_attitude", "false_detections"}


def test_quick_json_line():
    proc = subprocess.run([sys.executable, str(SCRIPT), "--quick", "--json"], capture_output=True, text=True,
                          timeout=240)
    assert proc.returncode == 0, proc.stderr[-2000:]
    lines = proc.stdout.strip().splitlines()
    data = json.loads(lines[-1])
    assert KEYS <= set(data)
    assert data["mode"] == "quick"
    # behaviour the numbers must show even in the quick run (not speed: that is the script's job)
    assert data["horiz_err_p95_pct"] < 1.0
    assert data["horiz_err_p95_pct_latest_attitude"] > 3 * data["horiz_err_p95_pct_history_sync"]
    assert data["false_detections"] == 0
    assert "## 3. throughput" in proc.stdout
