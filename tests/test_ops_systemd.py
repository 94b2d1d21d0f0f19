"""scripts/install-systemd writes a Type=notify unit with a watchdog, only where told."""

import shutil
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SCRIPT = REPO / "scripts" / "install-systemd"


def _run(*args, timeout=30):
    return subprocess.run([sys.executable, str(SCRIPT), *map(str, args)], capture_output=True, text=True, timeout=timeout)


def _fake_venv(tmp_path):
    venv = tmp_path / "venv"
    (venv / "bin").mkdir(parents=True)
    exe = venv / "bin" / "precland"
    exe.write_text("#!/bin/sh\nexit 0\n")
    exe.chmod(0o755)
    return venv


def test_installs_under_prefix_with_notify_watchdog_restart(tmp_path):
    venv = _fake_venv(tmp_path)
    cfg = tmp_path / "vehicle.yaml"
    cfg.write_text("{}\n")
    root = tmp_path / "root"
    r = _run("--config", cfg, "--venv", venv, "--prefix", root, "--watchdog-sec", "3", "--record-dir", tmp_path / "rec")
    assert r.returncode == 0, r.stderr
    unit = (root / "etc/systemd/system/precland.service").read_text()
    lines = set(unit.splitlines())
    assert "Type=notify" in lines
    assert "WatchdogSec=3" in lines
    assert "Restart=on-failure" in lines
    assert f"ExecStart={venv.resolve()}/bin/precland --config {cfg.resolve()}" in lines
    assert f"ReadWritePaths={(tmp_path / 'rec').resolve()}" in lines
    assert "@" not in "".join(l for l in unit.splitlines() if not l.startswith("#"))
    if shutil.which("systemd-analyze"):  # the real parser agrees the unit is valid
        v = subprocess.run(["systemd-analyze", "verify", str(root / "etc/systemd/system/precland.service")],
                           capture_output=True, text=True, timeout=60)
        assert v.returncode == 0, v.stderr


def test_dry_run_prints_and_writes_nothing_and_watchdog_can_be_off(tmp_path):
    venv = _fake_venv(tmp_path)
    cfg = tmp_path / "c.yaml"
    cfg.write_text("{}\n")
    r = _run("--config", cfg, "--venv", venv, "--dry-run", "--watchdog-sec", "0", "--prefix", tmp_path / "root")
    assert r.returncode == 0 and "Type=notify" in r.stdout
    keys = {l.split("=")[0] for l in r.stdout.splitlines() if "=" in l and not l.startswith("#")}
    assert "WatchdogSec" not in keys and "ReadWritePaths" not in keys  # optional lines dropped
    assert not (tmp_path / "root").exists()


def test_missing_config_or_binary_is_exit_2(tmp_path):
    venv = _fake_venv(tmp_path)
    r = _run("--config", tmp_path / "nope.yaml", "--venv", venv, "--prefix", tmp_path / "root")
    assert r.returncode == 2 and "not found" in r.stderr
    cfg = tmp_path / "c.yaml"
    cfg.write_text("{}\n")
    r = _run("--config", cfg, "--venv", tmp_path, "--prefix", tmp_path / "root")
    assert r.returncode == 2 and "bin/precland" in r.stderr
    r = _run("--config", cfg, "--venv", venv, "--user", "no-such-user-xyz", "--prefix", tmp_path / "root")
    assert r.returncode == 2 and "no such user" in r.stderr
    assert not (tmp_path / "root").exists()
