"""`precland --check` loads everything start-up loads, start-up fails the same way before opening any
link, relative paths resolve against the config file, and the shipped example vehicle configs pass."""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from companion.__main__ import main

ROOT = Path(__file__).resolve().parents[1]

ROS = """\
image_width: 752
image_height: 480
camera_name: ueye
camera_matrix:
  rows: 3
  cols: 3
  data: [431.2, 0, 377.1, 0, 430.8, 238.4, 0, 0, 1]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [-0.25, 0.07, 0.001, -0.0003, 0.0]
"""
MOUNT = "  R_q_c_rows: [0, -1, 0, -1, 0, 0, 0, 0, -1]\n  p_q_c_m: [0.06, 0, -0.09]\n"


def check(capsys, *argv: str) -> tuple[int, str, str]:
    """`precland ARGV --check` in this process: (exit status, stdout, stderr)."""
    try:
        rc = main([*argv, "--check"])
    except SystemExit as e:
        rc = int(e.code)
    out, err = capsys.readouterr()
    return rc, out, err


def one_error_line(err: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("config error: ")
    return lines[0]


@pytest.mark.parametrize(
    "yaml_text, extra, key, words",
    [
        ("camera:\n  calibration: nosuchcam\n", (), "camera.calibration", ["nosuchcam", "shipped: fisheye752"]),
        ("camera:\n  pad: nopad\n", (), "camera.pad", ["nopad", "shipped: ", "default"]),
        ("camera:\n  calibration: cams/missing.yaml\n", (), "camera.calibration", ["no such camera calibration file"]),
        ("camera:\n  calibration: ros.yaml\n", (), "camera.R_q_c_rows and camera.p_q_c_m", ["bare OpenCV / ROS"]),
        ("camera:\n  calibration: ros.yaml\n  R_q_c_rows: [1, 0, 0, 0, 1, 0, 0, 0, 1]\n", (), "camera.p_q_c_m", ["missing"]),
        ("camera:\n  source: sitl://127.0.0.1\n", (), "camera.source", ["sitl://HOST:PORT"]),
        ("{}\n", ("--camera", "sitl://127.0.0.1"), "camera.source", ["(command line)", "sitl://HOST:PORT"]),
        ("camera:\n  calibration: badcam.yaml\n", (), "camera.calibration", ["badcam.yaml", "fx_px"]),
        ("lander: nosuch_lander\n", (), "lander", ["no such lander config"]),
        ("lander: badlander.yaml\n", (), "lander", ["badlander.yaml", "vehicle.mass_kg"]),
        ("signing_key: nokey\n", (), "signing_key", ["signing key file not found"]),
        ("record_dir: afile\n", (), "record_dir", ["not a directory"]),
    ],
)
def test_check_refuses_what_start_up_would_refuse(tmp_path, capsys, yaml_text, extra, key, words) -> None:
    (tmp_path / "ros.yaml").write_text(ROS)
    (tmp_path / "badcam.yaml").write_text("width_px: 752\nheight_px: 480\nfx_px: -3\n")
    (tmp_path / "badlander.yaml").write_text("vehicle:\n  mass_kg: -1\n")
    (tmp_path / "afile").write_text("")
    cfg = tmp_path / "vehicle.yaml"
    cfg.write_text(yaml_text)
    rc, out, err = check(capsys, "--config", str(cfg), *extra)
    assert rc == 2, out + err
    line = one_error_line(err)
    assert str(cfg) in line and f": {key}: " in line, line
    for w in words:
        assert w in line, line


def test_bare_calibration_with_mount_passes_and_camera_device_need_not_exist(tmp_path, capsys) -> None:
    (tmp_path / "ros.yaml").write_text(ROS)
    cfg = tmp_path / "vehicle.yaml"
    cfg.write_text(f"camera:\n  source: /dev/precland-test-no-such-video\n  calibration: ros.yaml\n{MOUNT}")
    rc, out, err = check(capsys, "--config", str(cfg))
    assert rc == 0, err
    assert f"{cfg}: ok" in out
    assert "note: camera.source /dev/precland-test-no-such-video is not present now" in out


def test_start_up_refuses_a_bad_camera_before_opening_any_link(tmp_path) -> None:
    """The autopilot link's port is taken: a daemon that opened links first would exit 1 ("cannot open
    autopilot link"); one that loads the camera model first exits 2 naming the config and the key."""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    try:
        cfg = tmp_path / "vehicle.yaml"
        cfg.write_text(f"links:\n  autopilot: udpin://127.0.0.1:{port}\ncamera:\n  source: sitl://127.0.0.1:5600\n"
                       "  calibration: nosuchcam\nrecord_dir: null\n")
        r = subprocess.run([sys.executable, "-m", "companion", "--config", str(cfg)], cwd=ROOT,
                           capture_output=True, text=True, timeout=60)
        assert r.returncode == 2, r.stderr
        line = one_error_line(r.stderr)
        assert str(cfg) in line and "camera.calibration" in line and "nosuchcam" in line
        assert "link" not in r.stderr
    finally:
        s.close()


def test_relative_paths_resolve_against_the_config_file_not_the_cwd(tmp_path, capsys, monkeypatch) -> None:
    from companion.signing import create_key_file

    conf_dir = tmp_path / "etc"
    (conf_dir / "cams").mkdir(parents=True)
    (conf_dir / "cams" / "ros.yaml").write_text(ROS)
    create_key_file(conf_dir / "rel.key")
    cfg = conf_dir / "vehicle.yaml"
    cfg.write_text(f"signing_key: rel.key\nrecord_dir: recs\ncamera:\n  calibration: cams/ros.yaml\n{MOUNT}")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    rc, out, err = check(capsys, "--config", str(cfg))
    assert rc == 0, err
    assert f"flight records: {conf_dir / 'recs'} " in out
    assert not (conf_dir / "recs").exists()  # --check writes nothing
    # the same through a relative --config path
    monkeypatch.chdir(tmp_path)
    rc, out, err = check(capsys, "--config", "etc/vehicle.yaml")
    assert rc == 0, err
    # a missing key: the error shows the resolved path, not the one as written
    (conf_dir / "rel.key").unlink()
    rc, out, err = check(capsys, "--config", str(cfg))
    line = one_error_line(err)
    assert rc == 2 and f"signing_key: {conf_dir / 'rel.key'}: signing key file not found" in line, line


def test_duplicate_key_in_the_config_is_refused_with_line_and_key(tmp_path, capsys) -> None:
    cfg = tmp_path / "vehicle.yaml"
    cfg.write_text("control_hz: 50\ncamera:\n  pad: default\n  calibration: thesis65\n  pad: single020\n")
    rc, out, err = check(capsys, "--config", str(cfg))
    line = one_error_line(err)
    assert rc == 2 and str(cfg) in line and "camera.pad" in line and "line 5" in line and "line 3" in line


def test_duplicate_key_in_a_ros_calibration_is_refused(tmp_path, capsys) -> None:
    (tmp_path / "ros.yaml").write_text(ROS + "image_width: 640\n")
    cfg = tmp_path / "vehicle.yaml"
    cfg.write_text(f"camera:\n  calibration: ros.yaml\n{MOUNT}")
    rc, out, err = check(capsys, "--config", str(cfg))
    line = one_error_line(err)
    assert rc == 2 and str(cfg) in line and "camera.calibration" in line and "image_width" in line
    assert "duplicate key at line 13 (first at line 1)" in line


def test_sitl_presets_record_by_default_into_the_state_directory(capsys) -> None:
    state = Path(os.environ["XDG_STATE_HOME"])  # tests/conftest.py: a temp dir per test process
    for name in ("sitl-px4", "sitl-ardupilot"):
        rc, out, err = check(capsys, "--config", str(ROOT / "config" / f"{name}.yaml"))
        assert rc == 0, err
        assert f"flight records: {state / 'precland' / 'records'} " in out


@pytest.mark.parametrize("flavour", ["px4", "ardupilot"])
def test_example_vehicle_configs_pass_check(tmp_path, capsys, flavour) -> None:
    """As the example's header says: installed beside its calibration and a key made with
    companion.signing --create; the camera device and serial port need not exist."""
    from companion.signing import create_key_file

    for name in (f"vehicle-{flavour}.yaml", "camera-ros.yaml"):
        shutil.copy(ROOT / "config" / "examples" / name, tmp_path / name)
    create_key_file(tmp_path / "signing.key")
    cfg = tmp_path / f"vehicle-{flavour}.yaml"
    rc, out, err = check(capsys, "--config", str(cfg))
    assert rc == 0, err
    assert f"{cfg}: ok" in out
    from companion.config import load_companion_config

    c = load_companion_config(cfg)
    assert c.links.autopilot.startswith("serial:///dev/") and c.camera.source.startswith("/dev/video")
    assert c.autopilot == flavour and c.signing_key == str(tmp_path / "signing.key")
    assert c.camera.calibration == str(tmp_path / "camera-ros.yaml") and c.record_dir == "auto"


@pytest.mark.parametrize("word", ["none", "None", "'off'"])
def test_record_dir_none_in_the_file_means_no_records_not_a_directory_named_none(tmp_path, capsys, word) -> None:
    """YAML reads ``record_dir: none`` as the string "none": it must turn records off, as ``--record-dir
    none`` does, not write records into a directory called "none" beside the config."""
    from companion.config import load_companion_config as load_config

    (tmp_path / "cams").mkdir()
    (tmp_path / "cams" / "ros.yaml").write_text(ROS)
    cfg = tmp_path / "vehicle.yaml"
    cfg.write_text(f"record_dir: {word}\nsigning_state: {word}\ncamera:\n  calibration: cams/ros.yaml\n{MOUNT}")
    loaded = load_config(cfg)
    assert loaded.record_dir is None and loaded.signing_state is None
    rc, out, err = check(capsys, "--config", str(cfg))
    assert rc == 0, err
    assert "flight records: off" in out
    assert not list(tmp_path.glob("*none*")) and not list(tmp_path.glob("*off*"))
