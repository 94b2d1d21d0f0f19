"""Lockstep harness: whole landings of sitl World + Autopilot + Lander in simulated time."""

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from harness.fly import FlightResult, fly
from guidance.params import load_lander_config

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def thesis_run() -> FlightResult:
    # The 50 Hz loop with the tuned gains (config/lander_tuned.yaml); Table 4.1's gains land on the
    # pad too but not precisely (scripts/fly.py measures both).
    return fly("thesis", 1, control_hz=50, vision="synthetic", lander_cfg=load_lander_config("lander_tuned"))


def test_thesis_scenario_lands_on_the_pad(thesis_run):
    r = thesis_run
    assert r.success, r.reason
    assert r.outcome == "landed_on_pad"
    assert r.touchdown_error_m < 0.15
    stages = [p[2] for p in r.phases]
    for ph in ("RENDEZVOUS", "ACQUISITION", "TRACKING", "DESCENT", "FINAL", "LANDED"):
        assert ph in stages, stages
    assert abs(r.touchdown_vz_mps) < 1.5  # a landing, not a crash
    # the Lander ends the landing on contact evidence soon after the feet touch, never before
    assert 0.0 <= r.landed_after_contact_s < 1.5, r.landed_after_contact_s  # measured 1.04 s (the nav climb rate settling)
    assert 0.0 <= r.lift_after_contact_m < 0.05, r.lift_after_contact_m  # and it stayed on the deck


def test_result_is_json_and_has_the_table_4_2_layout(thesis_run):
    d = json.loads(json.dumps(thesis_run.to_dict()))
    for k in ("rendezvous_along_track_mps", "rendezvous_cross_track_m", "acquisition_x_m", "acquisition_y_m",
              "tracking_x_m", "tracking_y_m", "gps_x_m", "gps_y_m", "mag_yaw_deg"):
        assert k in d["rms"]
        assert d["rms"][k] is None or math.isfinite(d["rms"][k])
    assert d["touchdown"]["on_pad"] is True
    assert all(isinstance(p[3], str) and p[3] for p in d["phases"])
    # the relative-velocity estimate lags the truth by well under the thesis's ~0.46 s
    assert d["velocity_lag_s"] is not None and -0.1 < d["velocity_lag_s"] < 0.3


def test_deterministic_for_a_seed():
    a = fly("stationary", 7, control_hz=50, vision="synthetic", max_sim_s=20).to_dict()
    b = fly("stationary", 7, control_hz=50, vision="synthetic", max_sim_s=20).to_dict()
    for d in (a, b):
        d.pop("wall_time_s")
    assert a == b


def test_bad_arguments_are_refused():
    with pytest.raises(ValueError):
        fly("stationary", 1, control_hz=0.5)
    with pytest.raises(ValueError):
        fly("stationary", 1, vision="telepathy")


def test_fly_script_ends_with_one_json_line(tmp_path):
    cmd = [sys.executable, str(ROOT / "scripts" / "fly.py"), "--scenario", "stationary", "--seeds", "1",
           "--control-hz", "thesis", "--thesis", "--jobs", "1", "--plot", str(tmp_path), "--json"]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=240, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.strip().splitlines()
    summary = json.loads(lines[-1])
    for k in ("runs", "success_rate", "touchdown_error_p50_m", "touchdown_error_p95_m", "rms_tracking_x_m",
              "rms_tracking_y_m", "velocity_lag_s", "vision"):
        assert k in summary
    assert summary["runs"] == 1 and summary["vision"] == "synthetic"
    assert summary["success_rate"] == 1.0
    assert "0.3382" in out.stdout  # the thesis's number printed beside ours
    assert list(tmp_path.glob("*.png"))


def test_fly_script_defaults_are_what_a_vehicle_flies_and_thesis_is_named():
    """Issue 14 (friction): one default everywhere (rendered camera + lander_tuned, as campaign.py
    and the daemon presets); the thesis replication is `--thesis` (synthetic + lander)."""
    import importlib.util

    from harness.campaign import DEFAULT_LANDER

    spec = importlib.util.spec_from_file_location("fly_script", ROOT / "scripts" / "fly.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    a = mod.parse_args([])
    assert (a.vision, a.lander) == ("rendered", DEFAULT_LANDER) == ("rendered", "lander_tuned")
    assert a.vehicle_model == "config"
    a = mod.parse_args(["--thesis"])
    assert (a.vision, a.lander, a.vehicle_model) == ("synthetic", "lander", "exact")
    a = mod.parse_args(["--thesis", "--vision", "rendered"])
    assert (a.vision, a.lander) == ("rendered", "lander")
    import yaml

    for preset in ("sitl-px4.yaml", "sitl-ardupilot.yaml"):
        assert yaml.safe_load((ROOT / "config" / preset).read_text())["lander"] == DEFAULT_LANDER


def test_sitl_scenario_default_is_the_documented_thesis():
    out = subprocess.run([sys.executable, "-m", "sitl", "--help"], capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert out.returncode == 0 and "(default thesis)" in " ".join(out.stdout.split())


def test_fly_script_flies_an_autopilot_led_mode_and_refuses_a_contradicting_flavour():
    """Issue 15: scripts/fly.py --mode flies the autopilot's own precland with precland as the sensor."""
    cmd = [sys.executable, str(ROOT / "scripts" / "fly.py"), "--scenario", "stationary", "--seeds", "1",
           "--vision", "synthetic", "--mode", "px4_precland", "--jobs", "1", "--verbose", "--json"]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=400, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    assert "mode px4_precland" in out.stdout and "flavour px4" in out.stdout
    assert "[px4_precland: started" in out.stdout  # the run's reason names the autopilot-led landing
    assert json.loads(out.stdout.strip().splitlines()[-1])["success_rate"] == 1.0
    bad = subprocess.run([sys.executable, str(ROOT / "scripts" / "fly.py"), "--mode", "px4_precland", "--flavour", "ardupilot"],
                         capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert bad.returncode == 2 and "flies the px4 autopilot" in bad.stderr


def test_the_lander_flies_its_own_config_vehicle_model_unless_the_exact_one_is_asked_for():
    """Issue 12: by default the harness never hands the Lander the simulated airframe's parameters."""
    from guidance.params import load_lander_config

    cfg = load_lander_config("lander_tuned")
    assert cfg.vehicle.thrust_map == "linear"  # what the shipped config says (a user's linear thrust map)
    dbg: dict = {}
    fly("stationary", 1, vision="synthetic", lander_cfg=cfg, max_sim_s=1.0, _debug=dbg)
    assert dbg["lander"].cfg.vehicle == cfg.vehicle
    dbg = {}
    fly("stationary", 1, vision="synthetic", lander_cfg=cfg, max_sim_s=1.0, vehicle_model="exact", _debug=dbg)
    v = dbg["lander"].cfg.vehicle
    assert v.thrust_map == "quadratic" and v.thrust_map_a == pytest.approx(23.133)  # config/vehicles/pelican.yaml
    with pytest.raises(ValueError, match="vehicle_model"):
        fly("stationary", 1, vision="synthetic", vehicle_model="guess")


def test_fly_script_bad_scenario_is_a_config_error():
    out = subprocess.run([sys.executable, str(ROOT / "scripts" / "fly.py"), "--scenario", "nope"],
                         capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert out.returncode == 2 and "nope" in out.stderr


def test_ardupilot_thrust_as_climb_rate_lands():
    r = fly("stationary", 2, control_hz=20, vision="synthetic", flavour="ardupilot", ardupilot_thrust="climb_rate")
    assert r.success, r.reason
    assert r.flavour == "ardupilot"


def test_part_timers_do_not_change_the_flight_and_account_for_the_cpu():
    a = fly("stationary", 3, control_hz=50, vision="synthetic", max_sim_s=8).to_dict()
    parts: dict[str, float] = {}
    b = fly("stationary", 3, control_hz=50, vision="synthetic", max_sim_s=8, _part_cpu_s=parts).to_dict()
    for d in (a, b):
        d.pop("wall_time_s")
    assert a == b
    for p in ("world+autopilot", "lander", "camera capture", "camera process", "recorder", "harness loop"):
        assert p in parts and parts[p] >= 0.0, parts
    assert parts["world+autopilot"] > 0.0 and parts["lander"] > 0.0


def test_bench_landing_script_ends_with_one_json_line():
    cmd = [sys.executable, str(ROOT / "scripts" / "bench_landing.py"), "--scenario", "stationary", "--seeds", "1",
           "--vision", "synthetic"]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=240, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    summary = json.loads(out.stdout.strip().splitlines()[-1])
    assert summary["realtime_factor_synthetic"] > 0 and "realtime_factor_rendered" not in summary
    assert set(summary["parts_cpu_s_synthetic"]) >= {"world+autopilot", "lander", "recorder"}
    assert summary["rows"][0]["seed"] == 1


def test_recorder_q0_rotation_equals_scipy():
    import numpy as np
    from scipy.spatial.transform import Rotation

    from harness.fly import _rot_z_inv

    rng = np.random.default_rng(5)
    for yaw in rng.uniform(-4.0, 4.0, 50):
        v = rng.normal(0.0, 10.0, 3)
        assert np.allclose(_rot_z_inv(float(yaw), v), Rotation.from_euler("z", -yaw).apply(v), rtol=0, atol=1e-12)


def test_step_inertial_is_what_the_lander_would_compute_at_that_time():
    import numpy as np

    dbg: dict = {}
    fly("stationary", 2, control_hz=50, vision="synthetic", max_sim_s=6, _debug=dbg)
    L = dbg["lander"]
    L.step(dbg["world"].t_s + 0.02)  # (GPS may have been fused since the flight's last step)
    t, p_q, p_s = L.step_inertial
    assert t == dbg["world"].t_s + 0.02
    assert np.array_equal(p_q, L._veh.at(t)[0]) and np.array_equal(p_s, L._target_at(t)[0])


def test_rendezvous_along_track_error_is_scored_against_the_flown_v_m():
    from harness.fly import along_track_error_mps

    hd = np.array([0.0, math.pi / 2, math.pi / 2])
    v = np.array([[12.0, 0.0], [0.0, 12.0], [0.0, 3.0]])
    # the approach adapted to 12 m/s for a fast target: flying it exactly is no error, even though
    # the configured v_m is 3 m/s; a step that reported no v_m is scored against the configured one
    err = along_track_error_mps(v, hd, np.array([12.0, 12.0, np.nan]), 3.0)
    np.testing.assert_allclose(err, [0.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(along_track_error_mps(v[:1], hd[:1], np.array([10.0]), 3.0), [-2.0])


def test_fast_target_rendezvous_rms_uses_the_adapted_speed():
    # campaign_speed_10: v_m adapts from the configured 6 to ~12 m/s; the first 4 s accelerate towards it
    r = fly("campaign_speed_10", 1, control_hz=50, vision="synthetic", lander_cfg=load_lander_config("lander_tuned"),
            max_sim_s=4.5)
    along = r.rms["rendezvous_along_track_mps"]
    assert math.isfinite(along)
    # scored against the configured 6 m/s instead, the same flight gives 4.3 (the vehicle passes 6 m/s)
    assert along > 5.0, along


def test_plot_data_gps_relative_error_has_no_sample_before_the_first_fix():
    """Issue 14 (friction, plots): the GPS curve started with a spike from 0 (the core's placeholder
    positions before its first vehicle / target GPS fix)."""
    dbg: dict = {}
    fly("stationary", 1, vision="synthetic", max_sim_s=15.0, _debug=dbg)
    rows = dbg["recorder"].rows
    gps_rel = np.array([r[10] for r in rows])
    rel_e = np.array([r[5] for r in rows])[:, :2]
    assert not np.any(np.all(gps_rel == 0.0, axis=1))  # never the (0, 0) placeholder
    first = int(np.argmax(np.isfinite(gps_rel[:, 0])))
    assert np.isfinite(gps_rel[first]).all() and np.linalg.norm(gps_rel[first] - rel_e[first]) < 10.0


def test_phase_names_entered_close_together_go_on_different_label_rows():
    from harness.fly import phase_label_levels

    names = ["RENDEZVOUS", "ACQUISITION", "TRACKING", "DESCENT", "FINAL", "LANDED"]
    times = [1.0, 5.8, 6.2, 14.0, 38.0, 39.8]
    lev = phase_label_levels(times, names, span_s=40.0)
    assert lev[1] != lev[2] and lev[4] != lev[5]  # 0.4 s and 1.8 s apart: stacked
    assert lev[0] != lev[1] or times[1] - times[0] > 0.013 * 11 * 40  # RENDEZVOUS' width before ACQUISITION
    assert lev[3] == 0  # room again: back on the first row
