"""`python -m companion`: --help, config errors (one line naming file and key, exit 2), key-file refusal."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def run_cli(*args: str, timeout: float = 30.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "companion", *args], cwd=ROOT, capture_output=True, text=True, timeout=timeout)


def test_help_explains_commands_and_urls() -> None:
    r = run_cli("--help")
    assert r.returncode == 0
    for word in ("--config", "MAV_CMD_NAV_LAND", "param2=2", "MAV_CMD_USER_2", "udpin://", "serial://"):
        assert word in r.stdout


@pytest.mark.parametrize(
    "yaml_text, key, expected",
    [
        ("control_hz: 1000\n", "control_hz", "in [5.0, 400.0]"),
        ("links:\n  autopilot: udpin://0.0.0.0\n", "links.autopilot", "missing :port"),
        ("camera:\n  sourse: none\n", "camera.sourse", "unknown key"),
        ("autopilot: inav\n", "autopilot", "one of 'auto', 'px4', 'ardupilot'"),
        ("target:\n  source: ADSB\n", "target.source", "GLOBAL_POSITION_INT"),
        ("control_hz: [50\n", "line", "invalid YAML"),
        ("lander: nonexistent_lander\n", "lander", "no such lander config"),
        ("ardupilot:\n  max_guid_timeout_s: 0.01\n", "ardupilot.max_guid_timeout_s", "in [0.1, 30.0] s or null, got 0.01"),
    ],
)
def test_malformed_config_names_file_and_key_exit_2(tmp_path: Path, yaml_text: str, key: str, expected: str) -> None:
    cfg = tmp_path / "bad.yaml"
    cfg.write_text(yaml_text)
    r = run_cli("--config", str(cfg), "--check")
    assert r.returncode == 2, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, r.stderr
    assert str(cfg) in lines[0] and key in lines[0] and expected in lines[0]


def test_inline_lander_config_is_validated(tmp_path: Path) -> None:
    cfg = tmp_path / "c.yaml"
    cfg.write_text("lander:\n  tracking:\n    no_such_gain: 1\n")
    r = run_cli("--config", str(cfg), "--check")
    assert r.returncode == 2 and "lander.tracking.no_such_gain" in r.stderr and str(cfg) in r.stderr


def test_inline_lander_config_may_extend_a_shipped_one(tmp_path: Path) -> None:
    from companion.config import load_companion_config
    from companion.session import load_lander_cfg
    from guidance.params import load_lander_config

    cfg = tmp_path / "c.yaml"
    cfg.write_text("lander:\n  extends: lander_tuned\n  vehicle: {mass_kg: 0.5}\n")
    lc = load_lander_cfg(load_companion_config(cfg))
    tuned = load_lander_config("lander_tuned")
    assert lc.vehicle.mass_kg == 0.5 and lc.vehicle.max_tilt_deg == tuned.vehicle.max_tilt_deg and lc.tracking == tuned.tracking
    cfg.write_text("lander:\n  extends: no_such_lander\n")
    r = run_cli("--config", str(cfg), "--check")
    assert r.returncode == 2 and "lander.extends" in r.stderr and "no_such_lander" in r.stderr, r.stderr


def test_guid_timeout_maximum_defaults_to_1_s_and_null_leaves_the_parameter_alone(tmp_path: Path) -> None:
    from companion.config import CompanionConfig, load_companion_config

    assert CompanionConfig().ardupilot.max_guid_timeout_s == 1.0
    cfg = tmp_path / "c.yaml"
    cfg.write_text("ardupilot:\n  max_guid_timeout_s: null\n")
    assert load_companion_config(cfg).ardupilot.max_guid_timeout_s is None


def test_missing_config_file(tmp_path: Path) -> None:
    r = run_cli("--config", str(tmp_path / "nope.yaml"))
    assert r.returncode == 2 and "file not found" in r.stderr


def test_signing_key_readable_by_others_is_refused(tmp_path: Path) -> None:
    key = tmp_path / "key"
    key.write_text("00" * 32)
    os.chmod(key, 0o644)
    cfg = tmp_path / "c.yaml"
    cfg.write_text(f"signing_key: {key}\n")
    r = run_cli("--config", str(cfg), "--check")
    assert r.returncode == 2 and "signing_key" in r.stderr and "chmod 600" in r.stderr
    os.chmod(key, 0o600)
    assert run_cli("--config", str(cfg), "--check").returncode == 0


def test_shipped_sitl_presets_are_valid() -> None:
    for name in ("sitl-px4", "sitl-ardupilot"):
        r = run_cli("--config", f"config/{name}.yaml", "--check")
        assert r.returncode == 0, r.stderr


def test_port_in_use_is_a_clear_error(tmp_path: Path) -> None:
    import socket

    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    try:
        cfg = tmp_path / "c.yaml"
        cfg.write_text(f"links:\n  autopilot: udpin://127.0.0.1:{port}\n")
        r = run_cli("--config", str(cfg))
        assert r.returncode == 1 and f"udpin://127.0.0.1:{port}" in r.stderr
    finally:
        s.close()
