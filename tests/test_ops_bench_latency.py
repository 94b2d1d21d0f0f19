"""scripts/bench_latency.py: the measuring frame (record mode on a known record; a short pipeline run)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from companion.flight_record import FlightRecorder
from estimation.measurements import FrameMiss, PadObservation, Phase, Setpoint

REPO = Path(__file__).resolve().parents[1]
SCRIPT = REPO / "scripts" / "bench_latency.py"
sys.path.insert(0, str(REPO / "scripts"))
import bench_latency  # noqa: E402


def test_record_mode_latency_is_capture_to_first_following_setpoint(tmp_path):
    rec = FlightRecorder(tmp_path / "r", t_s=0.0, auto_flush=False)
    obs = lambda t_cap: PadObservation(t_cap, np.zeros(3), np.eye(3), Rotation.identity())  # noqa: E731
    sp = lambda t: Setpoint(t, 0, 0, 0, 0.5, Phase.TRACKING)  # noqa: E731
    # before the landing: the core is not stepped, no setpoint uses this one (deliver only)
    rec.detection(0.500, obs(0.490))
    rec.setpoint(1.000, 1.0, sp(1.0))  # the landing's steps begin
    # capture 1.000 -> delivered 1.012 -> step recorded 1.020: 20 ms
    rec.detection(1.012, obs(1.000))
    rec.setpoint(1.020, 1.02, sp(1.02))
    # two detections before one step: both used by it (1.060 - 1.030 = 30 ms, 1.060 - 1.045 = 15 ms)
    rec.detection(1.040, obs(1.030))
    rec.detection(1.050, FrameMiss(1.040))  # a miss carries no pad: not a latency sample
    rec.detection(1.055, obs(1.045))
    rec.setpoint(1.060, 1.06, sp(1.06))
    rec.setpoint(1.080, 1.08, sp(1.08))  # nothing pending: no sample
    rec.close()
    s = bench_latency.from_record(tmp_path / "r")
    assert s.frames == 5 and s.detections == 4
    assert np.allclose(s.setpoint_ms, [20.0, 30.0, 15.0])
    assert np.allclose(s.deliver_ms, [10.0, 12.0, 10.0, 10.0])


def test_cpu_of_a_pid_from_proc():
    # /proc/PID/stat of this very process agrees with os.times() (same kernel counters, 10 ms ticks)
    t_end = __import__("time").process_time() + 0.3
    while __import__("time").process_time() < t_end:
        pass
    t = os.times()
    assert abs(bench_latency.cpu_seconds_pid(os.getpid()) - (t.user + t.system)) < 0.05
    # a sleeping process uses ~nothing; a spinning one uses some (how much depends on the machine's load)
    idle = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(10)"])
    busy = subprocess.Popen([sys.executable, "-c", "import time\nt=time.time()\nwhile time.time()-t<10: pass"])
    try:
        __import__("time").sleep(0.5)  # past the interpreters' start-up
        assert bench_latency.sample_pid_cpu(idle.pid, 0.5) < 5.0
        assert bench_latency.sample_pid_cpu(busy.pid, 0.5) > 2.0
    finally:
        for p in (idle, busy):
            p.kill()
            p.wait(timeout=10)


def test_pipeline_run_ends_with_the_json_contract():
    r = subprocess.run([sys.executable, str(SCRIPT), "--mode", "pipeline", "--duration", "1.5", "--frames", "6", "--json"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    res = json.loads(r.stdout.strip().splitlines()[-1])
    for k in ("latency_p50_ms", "latency_p99_ms", "cpu_pct_one_core"):
        assert isinstance(res[k], float) and res[k] > 0, k
    assert res["latency_p50_ms"] <= res["latency_p99_ms"]
    assert res["detections"] > 10 and res["resolution"] == "752x480"  # the pad was really detected
    assert res["latency_p50_ms"] > res["detect_p50_ms"] > 0  # the setpoint comes after the detection
    assert res["schedule"] == "kick"  # the daemon's schedule: a frame's measurement steps the core
    # the per-stage breakdown is in the table
    for name in bench_latency.STAGES:
        assert f"  {name} " in r.stdout, name


def test_pipeline_detector_threads_runs_libapriltags_worker_pool():
    """--detector-threads 2 (measuring the library's pool for the daemon, docs/latency.md): the tracker's
    detection work moves to threads that are not Python's (the 'other' row), and the pad is still found."""
    r = subprocess.run([sys.executable, str(SCRIPT), "--mode", "pipeline", "--duration", "1.5", "--frames", "6", "--json",
                        "--detector-threads", "2"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    res = json.loads(r.stdout.strip().splitlines()[-1])
    assert res["detector_threads"] == 2 and res["detections"] > 5
    assert res["cpu_pct_threads"].get("other", 0.0) > 0.0  # libapriltag's workers did the detecting


def test_record_mode_prints_no_load_average_and_a_goal_the_setpoint_latency_can_meet(tmp_path, capsys):
    """Issue 14 (13): today's load average says nothing about a recorded flight; the goal line must be
    one the schedule the docstring describes can meet (the step follows the frame, no tick wait)."""
    rec = FlightRecorder(tmp_path / "r", t_s=0.0, auto_flush=False)
    rec.detection(1.012, PadObservation(1.0, np.zeros(3), np.eye(3), Rotation.identity()))
    rec.setpoint(1.020, 1.02, Setpoint(1.02, 0, 0, 0, 0.5, Phase.TRACKING))
    rec.close()
    assert bench_latency.main(["--mode", "record", "--record", str(tmp_path / "r")]) == 0
    text = capsys.readouterr().out
    assert "load average" not in text
    goal = [ln for ln in text.splitlines() if ln.startswith("goal:")][0]
    assert "setpoint p99 <= 10 ms" in goal and "CPU <= 15 %" in goal, goal
    assert "at once when a frame's measurement arrives" in " ".join((bench_latency.__doc__ or "").split())


def test_bench_landing_help_names_only_scenarios_that_exist():
    import re

    from sitl.scenario import list_scenarios

    text = subprocess.run([sys.executable, str(REPO / "scripts" / "bench_landing.py"), "--help"], capture_output=True,
                          text=True, timeout=60).stdout
    named = set(re.findall(r"--scenario ([a-z0-9_]+)", text)) | set(re.findall(r"scenario.*\(default ([a-z0-9_]+)\)", text))
    assert named and named <= set(list_scenarios()), named - set(list_scenarios())


def test_bench_mode_adds_the_loaded_run_and_kills_its_hog():
    r = subprocess.run([sys.executable, str(SCRIPT), "--duration", "1.5", "--frames", "6", "--rounds", "1",
                        "--landing", "none", "--json"], capture_output=True, text=True, timeout=240)
    assert r.returncode == 0, r.stderr
    res = json.loads(r.stdout.strip().splitlines()[-1])
    for k in ("latency_p50_ms", "latency_p99_ms", "cpu_pct_one_core", "latency_p99_ms_loaded"):
        assert isinstance(res[k], float) and res[k] > 0, k
    assert "landed_loaded" in res and res["landed_loaded"] is None  # no landing asked for
    assert "current   loaded" in r.stdout and "current   quiet" in r.stdout
    assert all(v[0] is not None and v[0] >= 0 for v in res["stages_ms"].values()), res["stages_ms"]


def test_cpu_hog_is_busy_at_normal_priority_and_always_killed():
    os.nice(0)
    with bench_latency.CpuHog(max_s=30.0, n=2) as hog:
        pids = [p.pid for p in hog.procs]
        assert bench_latency.sample_pid_cpu(pids[0], 0.5) > 2.0
        assert all(os.getpriority(os.PRIO_PROCESS, pid) == 0 for pid in pids)
        assert all(os.sched_getscheduler(pid) == os.SCHED_OTHER for pid in pids)
    for pid in pids:  # reaped and gone, long before their 30 s
        assert not Path(f"/proc/{pid}").exists()


def test_offline_mode_books_cpu_per_thread_and_its_setpoint_stream_is_reproducible():
    """--mode offline: the pipeline's work on a simulated clock; the same seed gives the same setpoint
    stream to the bit (what lets two trees be compared), the core tracks the pad, CPU is split by thread."""
    def run():
        r = subprocess.run([sys.executable, str(SCRIPT), "--mode", "offline", "--duration", "1.5", "--frames", "4",
                            "--lander", "lander_tuned", "--json"], capture_output=True, text=True, timeout=180)
        assert r.returncode == 0, r.stderr
        return json.loads(r.stdout.strip().splitlines()[-1])

    a, b = run(), run()
    assert a["setpoint_sha256"] == b["setpoint_sha256"] and len(a["setpoint_sha256"]) == 64
    assert a["lander"] == "lander_tuned" and a["phase"] in ("TRACKING", "DESCENT")
    n = a["counts"]
    assert n["steps"] >= 85 and n["frames"] == 45 and n["detections"] > 30 and n["imu"] == 75
    pc = a["cpu_pct"]
    assert pc["core_loop"] > 0 and pc["core_camera"] > 0 and pc["detector"] > 0
    assert a["loop_thread_pct"] == round(pc["core_loop"] + pc["encode"], 2)
    assert a["camera_thread_pct"] == round(pc["core_camera"] + pc["detector"], 2)
    assert a["cpu_pct_one_core"] == round(a["loop_thread_pct"] + a["camera_thread_pct"], 2)
