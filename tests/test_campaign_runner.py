"""Campaign tooling: local processes and Dask give identical rows; resumable; tables and CLI."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from harness.campaign import (
    RunSpec,
    ResultStore,
    comparable,
    expand,
    parse_seeds,
    resolve_scenarios,
    run_campaign,
    summarise,
    write_tables,
)

ROOT = Path(__file__).resolve().parents[1]
SPECS = expand(["stationary"], [1, 2], max_sim_s=6.0)


@pytest.mark.timeout(300)
def test_two_seed_campaign_identical_on_local_processes_and_dask(tmp_path):
    distributed = pytest.importorskip("distributed")
    local = run_campaign(SPECS, tmp_path / "local", workers=2, progress=False)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None, host="127.0.0.1") as cluster:
        with distributed.Client(cluster) as client:
            dask_rows = run_campaign(SPECS, tmp_path / "dask", scheduler=client, progress=False)
    assert [r["key"] for r in local] == [s.key for s in SPECS]
    assert all(r.get("outcome") != "error" for r in local), [r.get("reason") for r in local]
    assert [comparable(r) for r in local] == [comparable(r) for r in dask_rows]
    # The two seeds really are different flights (the comparison is not vacuous).
    assert comparable(local[0])["rms"] != comparable(local[1])["rms"]


def _boom(spec):
    raise AssertionError(f"{spec.key} was flown again")


def _fake(spec):
    return {"key": spec.key, "scenario": spec.scenario, "seed": spec.seed, "success": spec.seed % 2 == 1,
            "outcome": "landed_on_pad" if spec.seed % 2 else "aborted", "reason": "x" if spec.seed % 2 else "lost",
            "touchdown_error_m": 0.01 * spec.seed, "rms": {"tracking_x_m": 0.1, "tracking_y_m": 0.2},
            "touchdown": {"pad_x_m": 0.0, "pad_y_m": 0.01, "t_s": 30.0 + spec.seed}, "wall_time_s": 1.0}


def test_resumable_finished_runs_are_not_flown_again(tmp_path):
    specs = expand(["a"], [1, 2, 3])
    rows1 = run_campaign(specs[:2], tmp_path, workers=1, progress=False, runner=_fake)
    # A line cut by a kill is ignored and that run redone.
    with (tmp_path / "runs.jsonl").open("a") as f:
        f.write('{"key": "a|3|synth')
    rows2 = run_campaign(specs, tmp_path, workers=1, progress=False, runner=lambda s: _fake(s) if s.seed == 3 else _boom(s))
    assert rows2[:2] == rows1
    assert rows2[2]["seed"] == 3
    assert run_campaign(specs, tmp_path, workers=1, progress=False, runner=_boom) == rows2
    assert len(ResultStore(tmp_path / "runs.jsonl").rows) == 3


def test_error_rows_are_retried_on_resume(tmp_path):
    specs = expand(["a"], [1, 2])
    first = run_campaign(specs, tmp_path, workers=1, progress=False,
                         runner=lambda s: {"key": s.key, "scenario": "a", "seed": s.seed, "outcome": "error",
                                           "success": False, "reason": "ConfigError"})
    assert all(r["outcome"] == "error" for r in first)
    again = run_campaign(specs, tmp_path, workers=1, progress=False, runner=_fake)
    assert [r["outcome"] for r in again] == ["landed_on_pad", "aborted"]


def test_seed_major_order_covers_scenarios_evenly():
    specs = expand(["a", "b"], [1, 2], seed_major=True)
    assert [(s.scenario, s.seed) for s in specs] == [("a", 1), ("b", 1), ("a", 2), ("b", 2)]


def test_summary_statistics_and_tables(tmp_path):
    rows = [_fake(s) for s in expand(["a", "b"], range(1, 11))]
    summ = summarise(rows)
    assert [s["scenario"] for s in summ] == ["a", "b"]
    a = summ[0]
    assert a["runs"] == 10 and a["success_rate"] == pytest.approx(0.5)
    assert a["touchdown_error_p50_m"] == pytest.approx(0.055)
    assert a["touchdown_error_p95_m"] == pytest.approx(0.0955)
    assert a["rms_tracking_y_m"] == pytest.approx(0.2)
    assert a["failure_reasons"] == {"lost": 5}
    from harness.campaign import reason_class

    assert reason_class("touchdown on the ground, 0.621 m from the pad centre") == \
        reason_class("touchdown on the ground, 0.5 m from the pad centre") == "touchdown on the ground, # m from the pad centre"
    write_tables(rows, summ, tmp_path)
    data = json.loads((tmp_path / "summary.json").read_text())
    for key in ("scenario", "runs", "success_rate", "touchdown_error_p50_m", "touchdown_error_p95_m",
                "rms_tracking_x_m", "rms_tracking_y_m"):
        assert key in data[0]
    assert (tmp_path / "runs.csv").read_text().count("\n") == 21


def test_lift_offs_after_contact_are_counted_of_the_runs_that_measured_them():
    from harness.report import _lifted

    rows = [_fake(s) for s in expand(["a"], range(1, 5))]
    rows[0]["lift_after_contact_m"] = 0.30  # flew on after the first contact
    rows[1]["lift_after_contact_m"] = 0.01  # a gear bounce
    rows[2]["lift_after_contact_m"] = float("nan")  # no contact
    # rows[3]: an older runs.jsonl row without the field
    s = summarise(rows)[0]
    assert (s["lifted_after_contact"], s["lift_measured"]) == (1, 2)
    assert _lifted(s) == "1 of 2" and _lifted({"lift_measured": 0}) == "-"


def test_seed_and_scenario_parsing():
    assert parse_seeds("1-3,7,5-6") == [1, 2, 3, 5, 6, 7]
    with pytest.raises(ValueError):
        parse_seeds("5-1")
    with pytest.raises(ValueError):
        parse_seeds("x")
    assert "thesis" in resolve_scenarios("all") and "campaign_gps_glitch" in resolve_scenarios("all")
    with pytest.raises(ValueError, match="unknown scenario"):
        resolve_scenarios("thesis,nope")


def test_every_campaign_scenario_loads():
    from harness.campaign import split_grid_name
    from sitl.scenario import load_scenario

    for name in resolve_scenarios("all"):  # a row may be "scenario@lander" (issue 11's before / after)
        assert load_scenario(split_grid_name(name)[0]).duration_s > 0


def test_run_one_turns_an_exception_into_an_error_row():
    from harness.campaign import run_one

    row = run_one(RunSpec("stationary", 1, vision="bogus"))
    assert row["outcome"] == "error" and "vision" in row["reason"] and row["success"] is False


def test_the_lander_config_is_part_of_a_run_and_of_its_key(tmp_path):
    from harness.campaign import DEFAULT_LANDER, run_one

    assert RunSpec("stationary", 1).lander == DEFAULT_LANDER == "lander_tuned"
    # Rows flown with other gains must never be taken for finished runs of the default ones.
    assert RunSpec("stationary", 1, lander="lander").key != RunSpec("stationary", 1).key
    bad = tmp_path / "broken_lander.yaml"
    bad.write_text("tracking: {k_r_p: -3}\n")
    row = run_one(RunSpec("stationary", 1, max_sim_s=2.0, lander=str(bad)))
    assert row["outcome"] == "error" and "k_r_p" in row["reason"]
    a = run_one(RunSpec("stationary", 1, max_sim_s=6.0, lander="lander"))
    b = run_one(RunSpec("stationary", 1, max_sim_s=6.0, lander="lander_tuned"))
    assert a["outcome"] != "error" and b["outcome"] != "error"
    assert a["rms"] != b["rms"]  # the gains really reached the flight


def test_cli_refuses_a_missing_lander_config(tmp_path):
    r = subprocess.run([sys.executable, str(ROOT / "scripts" / "campaign.py"), "--scenarios", "stationary",
                        "--seeds", "1", "--out", str(tmp_path / "c"), "--lander", "no_such_lander"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "no_such_lander" in r.stderr
    assert not (tmp_path / "c" / "runs.jsonl").exists()


@pytest.mark.timeout(300)
def test_cli_writes_summary_and_report(tmp_path):
    out = tmp_path / "c"
    cmd = [sys.executable, str(ROOT / "scripts" / "campaign.py"), "--scenarios", "stationary", "--seeds", "1",
           "--out", str(out), "--max-sim-s", "4", "--workers", "1", "--no-progress"]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=240)
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout.strip().splitlines()[-1])["runs"] == 1
    summary = json.loads((out / "summary.json").read_text())
    assert summary[0]["scenario"] == "stationary" and summary[0]["runs"] == 1
    report = (out / "report.md").read_text()
    assert "| stationary | 1 |" in report and "success_by_scenario.png" in report
    assert (out / "plots").exists() and list((out / "plots").glob("*.png"))
    # Second invocation: resumable, nothing flown.
    p2 = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
    assert p2.returncode == 0
    bad = subprocess.run(cmd[:2] + ["--seeds", "9-1", "--out", str(out)], capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "bad seed range" in bad.stderr


def test_report_has_table_4_2_layout_failure_reasons_and_figures(tmp_path):
    from harness.report import write_report

    rows = [_fake(s) for s in expand(["thesis", "campaign_speed_5"], range(1, 5))]
    for r in rows:
        r["rms"].update({"acquisition_x_m": 1.0, "rendezvous_cross_track_m": 2.0})
    summ = summarise(rows)
    path = write_report(rows, summ, tmp_path, command="python scripts/campaign.py --seeds 1-4", code_version="abc123")
    text = path.read_text()
    assert "| Target Tracking | X-Position (m) | 0.1000 | 0.3382 |" in text
    assert "| Target Acquisition | X-Position (m) | 1.0000 | 1.1734 |" in text
    assert "2 x lost" in text and "commit abc123" in text
    for png in ("success_by_scenario.png", "touchdown_scatter.png", "success_vs_speed_wind.png", "touchdown_error_box.png"):
        assert (tmp_path / png).stat().st_size > 1000 and f"]({png})" in text


def test_campaign_workers_tune_the_collector_once_and_keep_higher_settings():
    import gc

    from harness.campaign import BATCH_GC_THRESHOLD, tune_gc_for_batch

    old = gc.get_threshold()
    try:
        gc.set_threshold(700, 10, 10)
        tune_gc_for_batch()
        assert gc.get_threshold() == (BATCH_GC_THRESHOLD, 10, 10)
        gc.set_threshold(10 * BATCH_GC_THRESHOLD, 10, 10)
        tune_gc_for_batch()  # a user's higher threshold is not lowered
        assert gc.get_threshold()[0] == 10 * BATCH_GC_THRESHOLD
    finally:
        gc.set_threshold(*old)


def test_report_speed_table_comes_from_the_rows_so_it_survives_resuming(tmp_path):
    from harness.report import write_report

    rows = []
    for s in expand(["thesis", "stationary"], [1, 2]):
        r = _fake(s)
        r.update(sim_time_s=40.0 if s.scenario == "thesis" else 10.0, wall_time_s=4.0 if s.scenario == "thesis" else 2.0)
        rows.append(r)
    rows.append({**_fake(RunSpec("thesis", 3)), "outcome": "error", "sim_time_s": 0.0, "wall_time_s": 99.0})
    text = write_report(rows, summarise(rows), tmp_path, code_version="abc1234").read_text()
    assert "| thesis | 2 | 40.0 | 4.00 | 10.0x |" in text  # the crashed run is not counted as flying time
    assert "| stationary | 2 | 10.0 | 2.00 | 5.0x |" in text
    assert "| **all** | 4 | | 12 s in all | 8.3x |" in text
    assert "commit abc1234" in text and "+dirty" not in text


def test_report_scenario_styles_are_distinct_so_points_need_no_overlapping_labels():
    """Issue 14 (friction, plots): success vs speed / wind named each point with text that printed over its
    neighbours; each scenario now has its own colour + marker and a legend."""
    from harness.report import scenario_styles

    names = [f"s{i}" for i in range(30)]
    styles = scenario_styles(names)
    assert len({(tuple(c), m) for c, m in styles.values()}) == len(names)


def test_a_scenario_at_lander_row_draws_its_own_plot_beside_the_plain_rows(tmp_path):
    """fly() names a plot by scenario file and seed; "stationary@lander" must not overwrite "stationary"'s
    (the committed report's stamp_early_50 seed-1 plot could be the legacy row's flight)."""
    from harness.campaign import RunSpec, run_one

    plots = tmp_path / "plots"
    rows = [run_one(RunSpec(name, 1, max_sim_s=3.0), plot_dir=str(plots), plot_seeds=(1,))
            for name in ("stationary", "stationary@lander_tuned_legacy")]
    assert all(r["outcome"] != "error" for r in rows), [r.get("traceback") for r in rows]
    names = sorted(p.name for p in plots.glob("*.png"))
    assert names == ["stationary_seed1_px4_50.0.png", "stationary_seed1_px4_50.0@lander_tuned_legacy.png"], names
    assert rows[1]["plot_path"].endswith("@lander_tuned_legacy.png")
