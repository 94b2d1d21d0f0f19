"""Touchdown on the pad or the ground, the outcome record, camera/pad poses, target motions, truth log."""

import json
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from config.loader import ConfigError
from sitl.scenario import DisturbanceConfig, Scenario, StartConfig, TargetConfig, WindConfig, load_scenario
from sitl.target import TargetMotion
from sitl.truth_log import read_truth_log
from sitl.world import World


def _world(target: TargetConfig, p0=(0.0, 0.0, 2.0), v0=(0.0, 0.0, 0.0), seed=1) -> World:
    sc = Scenario(start=StartConfig(mode="airborne", p_e_m=p0, v_e_mps=v0, yaw_deg=0.0), wind=WindConfig(),
                  disturbance=DisturbanceConfig(), target=target)
    return World(sc, seed)


def _descend(w: World, thrust_frac=0.85, t_max=10.0, R=None):
    R = Rotation.identity() if R is None else R
    n = 0
    while w.touchdown is None and n * 0.02 < t_max:
        w.command_attitude(R, thrust_frac * w.hover_thrust_norm)
        w.step(0.02)
        n += 1
    return w.touchdown


def test_touchdown_on_a_stationary_pad():
    w = _world(TargetConfig(p0_e_m=(0.2, -0.1, 0.0), deck_height_m=0.3, deck_size_m=1.0))
    td = _descend(w)
    assert td is not None and td.on_pad and td.surface == "pad"
    assert td.error_m == pytest.approx(math.hypot(0.2, 0.1), abs=0.01)
    assert (td.pad_x_m, td.pad_y_m) == pytest.approx((-0.2, 0.1), abs=0.01)
    assert td.vz_mps < -0.3 and td.vh_rel_mps < 0.05 and td.tilt_deg < 1.0
    # it rests on the deck afterwards, feet on the deck top
    w.command_motors_off()
    w.step(1.0)
    tr = w.truth()
    assert tr.contact == "pad" and tr.on_ground
    assert tr.p_e_m[2] == pytest.approx(0.3 + w.vehicle.gear_height_m, abs=1e-6)
    assert json.loads("{" + td.to_json()[1:])["on_pad"] is True


def test_touchdown_on_the_ground_beside_the_pad():
    w = _world(TargetConfig(p0_e_m=(3.0, 0.0, 0.0), deck_height_m=0.3, deck_size_m=1.0))
    td = _descend(w)
    assert td is not None and not td.on_pad and td.surface == "ground"
    assert td.error_m == pytest.approx(3.0, abs=0.01)
    assert td.pad_x_m == pytest.approx(-3.0, abs=0.01)
    assert w.truth().p_e_m[2] == pytest.approx(w.vehicle.gear_height_m)


def test_touchdown_on_a_moving_pad_records_relative_speed_and_rides_along():
    tgt = TargetConfig(motion="straight", p0_e_m=(0.0, 0.0, 0.0), heading_deg=0.0, speed_mps=2.0,
                       deck_height_m=0.3, deck_size_m=1.5)
    w = _world(tgt, p0=(0.0, 0.0, 1.2), v0=(2.0, 0.0, 0.0))
    td = _descend(w, thrust_frac=0.6)
    assert td is not None and td.on_pad
    # matched the target's velocity, less what still-air drag took off during the drop
    assert td.vh_rel_mps < 0.3
    assert td.vh_rel_mps == pytest.approx(abs(td.v_e_mps[0] - 2.0), abs=1e-6)
    w.command_motors_off()
    w.step(2.0)
    tr = w.truth()
    assert tr.contact == "pad"
    assert tr.v_e_mps == pytest.approx([2.0, 0.0, 0.0], abs=1e-6)
    assert tr.p_e_m[0] - tr.pad_p_e_m[0] == pytest.approx(td.pad_x_m, abs=1e-6)


def test_touchdown_fast_across_the_pad_is_reported():
    tgt = TargetConfig(p0_e_m=(0.0, 0.0, 0.0), deck_height_m=0.3, deck_size_m=1.0)
    w = _world(tgt, p0=(-0.5, 0.0, 0.8), v0=(1.5, 0.0, -0.5))
    td = _descend(w, thrust_frac=0.5)
    assert td is not None and td.on_pad and td.vh_rel_mps == pytest.approx(1.5, abs=0.1)


def test_ground_start_records_no_touchdown_until_after_a_flight():
    w = World(load_scenario("hover"), 1)
    assert w.on_ground and w.contact == "ground" and not w.armed
    w.step(2.0)
    assert w.touchdown is None and w.truth().p_e_m[2] == pytest.approx(w.vehicle.gear_height_m)
    # idle thrust on the ground does not lift off; climb thrust does
    w.command_attitude(Rotation.from_euler("z", 90, degrees=True), 0.3)
    w.step(1.0)
    assert w.on_ground
    w.command_attitude(Rotation.from_euler("z", 90, degrees=True), 0.6)
    w.step(1.5)
    assert not w.on_ground and w.truth().p_e_m[2] > 0.5
    assert w.touchdown is None
    td = _descend(w, R=Rotation.from_euler("z", 90, degrees=True))
    assert td is not None and not td.on_pad and w.touchdown is td
    # a second contact does not overwrite the first
    w.command_attitude(Rotation.from_euler("z", 90, degrees=True), 0.6)
    w.step(1.0)
    _descend(w, R=Rotation.from_euler("z", 90, degrees=True))
    assert w.touchdown is td


def test_landing_on_a_rolling_ship_deck_reports_tilt_relative_to_the_deck():
    sc = load_scenario("ship")
    tgt = TargetConfig(motion="ship", speed_mps=0.0, deck_height_m=2.0, deck_size_m=6.0, heave_amp_m=0.5,
                       roll_amp_deg=5.0, pitch_amp_deg=2.0)
    w = _world(tgt, p0=(0.0, 0.0, 4.5))
    td = _descend(w, thrust_frac=0.8)
    assert td is not None and td.on_pad
    assert td.tilt_deg < 1.0  # the vehicle was level...
    deck_tilt = math.degrees(np.arccos(w.pad_pose(td.t_s)[0].as_matrix()[2, 2]))
    assert td.tilt_rel_deg == pytest.approx(deck_tilt, abs=1.0)  # ...the deck was not
    w.command_motors_off()
    w.step(3.0)
    tr = w.truth()
    # rides the deck: body z along the deck normal
    assert tr.contact == "pad"
    assert tr.R_e_q.as_matrix()[:, 2] @ tr.R_e_m.as_matrix()[:, 2] == pytest.approx(1.0, abs=1e-9)
    assert sc.target.motion == "ship"


def test_camera_pose_composes_the_extrinsic_and_interpolates_history():
    w = _world(TargetConfig(p0_e_m=(100.0, 0.0, 0.0)), p0=(0.0, 0.0, 10.0))
    R_q_c = Rotation.from_matrix([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])  # looking down
    p_q_c = np.array([0.05, 0.0, -0.08])
    snaps = []
    for i in range(60):
        w.command_attitude(Rotation.from_euler("x", 0.1 * math.sin(i / 5)), w.hover_thrust_norm, yaw_rate_radps=0.8)
        w.step(0.02)
        tr = w.truth()
        snaps.append((tr.t_s, tr.R_e_q, tr.p_e_m))
    t_now = w.t_s
    R_e_c, p_e_c = w.camera_pose(R_q_c, p_q_c)
    tr = w.truth()
    assert (R_e_c * (tr.R_e_q * R_q_c).inv()).magnitude() < 1e-9
    assert p_e_c == pytest.approx(tr.p_e_m + tr.R_e_q.apply(p_q_c), abs=1e-9)
    # an instant in the past, exactly on a recorded step
    t0, R0, p0 = snaps[30]
    R_e_c0, p_e_c0 = w.camera_pose(R_q_c, p_q_c, t0)
    assert (R_e_c0 * (R0 * R_q_c).inv()).magnitude() < 1e-9
    # between steps: close to both neighbours' average
    t1, R1, p1 = snaps[31]
    _, pm = w.vehicle_pose(0.5 * (t0 + t1))
    assert pm == pytest.approx(0.5 * (p0 + p1), abs=1e-3)
    with pytest.raises(ValueError, match="history"):
        w.camera_pose(R_q_c, p_q_c, t_now + 0.5)
    with pytest.raises(ValueError, match="history"):
        w.camera_pose(R_q_c, p_q_c, t_now - 5.0)


@pytest.mark.parametrize("name", ["stationary", "straight", "thesis", "arc_then_straight", "ship"])
def test_target_motions_are_consistent(name):
    cfg = load_scenario(name).target
    m = TargetMotion(cfg)
    ts = np.arange(0.0, 60.0, 0.05)
    p = np.array([m.state(t).p_ref_e_m for t in ts])
    v = np.array([m.state(t).v_e_mps for t in ts])
    # velocity is the derivative of position (closed forms agree)
    dp = np.gradient(p, ts, axis=0)
    assert np.abs(dp[2:-2] - v[2:-2]).max() < 0.02 + 0.05 * (cfg.motion == "arc_then_straight")
    speed = np.hypot(v[:, 0], v[:, 1])
    assert speed == pytest.approx(np.full_like(speed, cfg.speed_mps), abs=1e-9)
    if cfg.motion == "arc":
        # constant radius about the arc centre
        r = cfg.speed_mps / math.radians(cfg.turn_rate_dps)
        psi0 = math.radians(cfg.heading_deg)
        c = np.array(cfg.p0_e_m[:2]) + r * np.array([-math.sin(psi0), math.cos(psi0)])
        assert np.linalg.norm(p[:, :2] - c, axis=1) == pytest.approx(np.full(len(ts), abs(r)), abs=1e-6)
    if cfg.motion == "ship":
        z = np.array([m.state(t).pad_p_e_m[2] for t in ts])
        assert z.max() - z.min() > 1.5  # heave 1 m amplitude + roll/pitch lever
        tilt = [math.degrees(math.acos(m.state(t).R_e_m[2, 2])) for t in ts]
        assert max(tilt) > 4.0


def test_world_pad_pose_matches_truth():
    w = World(load_scenario("thesis"), 2)
    w.step(3.0)
    R, p = w.pad_pose()
    tr = w.truth()
    assert p == pytest.approx(tr.pad_p_e_m) and (R * tr.R_e_m.inv()).magnitude() < 1e-12
    R5, p5 = w.pad_pose(100.0)  # the closed form is valid at any time
    assert np.linalg.norm(p5 - p) > 50.0


def test_truth_log_round_trip(tmp_path):
    path = tmp_path / "truth.jsonl"
    w = _world(TargetConfig(p0_e_m=(0.0, 0.0, 0.0), deck_height_m=0.3))
    w.start_truth_log(path, rate_hz=25.0)
    _descend(w)
    w.step(0.5)
    w.close()
    log = read_truth_log(path)
    assert log["header"]["seed"] == 1 and log["header"]["scenario"]["target"]["deck_height_m"] == 0.3
    assert log["touchdown"]["on_pad"] is True
    t = log["t"]
    assert np.diff(t) == pytest.approx(np.full(len(t) - 1, 0.04), abs=1e-6)
    assert log["p"].shape == (len(t), 3) and log["q"].shape == (len(t), 4)
    assert log["on_ground"][0] == False and log["on_ground"][-1] == True  # noqa: E712
    # a truncated last line (killed process) is tolerated
    with open(path, "a") as f:
        f.write('{"kind": "truth", "t": 9')
    assert len(read_truth_log(path)["t"]) == len(t)


def test_scenario_errors_name_the_key(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("physics_rate_hz: 400\nattitude_rate_hz: 200\n")  # 250 Hz IMU does not divide 400 Hz
    with pytest.raises(ConfigError, match="imu.rate_hz"):
        load_scenario(bad)
    bad.write_text("target: {motion: hovercraft}\n")
    with pytest.raises(ConfigError, match="target.motion"):
        load_scenario(bad)
    bad.write_text("wind: {base_e_mps: [1, 2]}\n")
    with pytest.raises(ConfigError, match="wind.base_e_mps"):
        load_scenario(bad)
    with pytest.raises(ConfigError, match="no such scenario"):
        load_scenario("does_not_exist")


def test_shipped_scenarios_load_and_start_as_documented():
    hover = World(load_scenario("hover"), 0)
    assert hover.on_ground and not hover.armed and np.allclose(hover.truth().p_e_m[:2], 0.0)
    th = World(load_scenario("thesis"), 0)
    tr = th.truth()
    assert th.armed and not th.on_ground and tr.p_e_m[2] == pytest.approx(10.0)
    d = np.linalg.norm(tr.pad_p_e_m[:2] - tr.p_e_m[:2])
    assert 60.0 <= d <= 80.0
    assert th.scenario.wind.base_e_mps == (3.0, -4.0, 0.2) and th.wind.turbulent
    assert th.scenario.target.motion == "arc"
    from sitl.scenario import list_scenarios

    names = list_scenarios()
    assert {"hover", "thesis", "stationary", "straight", "arc_then_straight", "ship"} <= set(names)
    for name in names:  # every shipped scenario (campaign ones too) loads, builds and steps
        w = World(load_scenario(name), 0)
        w.step(0.1)
        assert np.all(np.isfinite(w.truth().p_e_m))


def test_scenario_dotted_overrides_are_validated():
    sc = load_scenario("thesis")
    s2 = sc.with_settings({"target.speed_mps": 5.0, "gps_glitch.t_s": 20.0, "vision_dropouts": [[10, 2]]})
    assert s2.target.speed_mps == 5.0 and s2.gps_glitch.t_s == 20.0 and s2.vision_dropouts == ((10.0, 2.0),)
    assert s2.gps_glitch.offset_e_m == (20.0, 0.0, 0.0)  # the campaigns' 20 m glitch by default
    assert sc.target.speed_mps == 1.5  # the original is untouched (frozen)
    with pytest.raises(ConfigError, match="target.sped: unknown key"):
        sc.with_settings({"target.sped": 1})
    with pytest.raises(ConfigError, match="target.speed_mps"):
        sc.with_settings({"target.speed_mps": -1})
    with pytest.raises(ConfigError, match="physics_rate_hz"):
        sc.with_settings({"physics_rate_hz": 300.0})


def test_history_stays_uniform_after_repositioning():
    w = _world(TargetConfig(p0_e_m=(100.0, 0.0, 0.0)), p0=(0.0, 0.0, 10.0))
    seen = {}
    for _ in range(10):
        w.command_attitude(Rotation.identity(), w.hover_thrust_norm * 1.1)
        w.step(0.01)
        seen[round(w.t_s, 6)] = w.truth().p_e_m
    w.set_initial_state(np.array([5.0, 5.0, 20.0]), motors_on=True)  # a teleport at the same instant
    for _ in range(10):
        w.command_attitude(Rotation.identity(), w.hover_thrust_norm * 1.1)
        w.step(0.01)
    for t in (0.05, 0.08):
        _, p = w.vehicle_pose(t)
        assert p == pytest.approx(seen[t], abs=1e-12)
    _, p = w.vehicle_pose(0.1)
    assert p == pytest.approx([5.0, 5.0, 20.0])


def test_ground_start_on_the_deck_rests_on_the_pad():
    sc = Scenario(wind=WindConfig(), target=TargetConfig(p0_e_m=(0.1, 0.0, 0.0), deck_height_m=0.5, deck_size_m=1.0))
    w = World(sc, 1)
    assert w.contact == "pad" and w.touchdown is None
    w.step(1.0)
    assert w.truth().p_e_m[2] == pytest.approx(0.5 + w.vehicle.gear_height_m)
    assert w.truth().contact == "pad" and w.touchdown is None  # resting is not a touchdown


@pytest.mark.parametrize("y, on_pad", [(-1.0, True), (0.8, False)])
def test_rectangular_deck_like_the_rendered_pad(y, on_pad):
    # the default pad file's deck: x in [-0.6, 0.6], y in [-1.25, 0.55] around the landing point
    tgt = TargetConfig(p0_e_m=(0.0, 0.0, 0.0), deck_height_m=0.3, deck_m=(-0.6, 0.6, -1.25, 0.55))
    w = _world(tgt, p0=(0.0, y, 1.5))
    td = _descend(w)
    assert td is not None and td.on_pad is on_pad
    assert td.pad_y_m == pytest.approx(y, abs=0.01) and td.error_m == pytest.approx(abs(y), abs=0.01)


def test_deck_rectangle_must_contain_the_pad_centre(tmp_path):
    bad = tmp_path / "deck.yaml"
    bad.write_text("target: {deck_m: [0.1, 1.0, -1.0, 1.0]}\n")
    with pytest.raises(ConfigError, match="deck_m"):
        load_scenario(bad)
