"""scripts/install-systemd writes a Type=notify unit with a watchdog, only where told."""

import shutil
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SCRIPT = REPO / "scripts" / "install-systemd"


def _run(*args, timeout=180):  # the installer runs `precland --check`: seconds on a loaded machine
    return subprocess.run([sys.executable, str(SCRIPT), *map(str, args)], capture_output=True, text=True, timeout=timeout)


def _fake_venv(tmp_path):
    """A venv whose bin/precland is this checkout's daemon (the installer runs its --check)."""
    venv = tmp_path / "venv"
    (venv / "bin").mkdir(parents=True)
    exe = venv / "bin" / "precland"
    exe.write_text(f'#!/bin/sh\nPYTHONPATH="{REPO}" exec "{sys.executable}" -m companion "$@"\n')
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
    rec = (tmp_path / "rec").resolve()
    assert f"ExecStart={venv.resolve()}/bin/precland --config {cfg.resolve()} --record-dir {rec}" in lines
    assert f"ReadWritePaths={rec}" in lines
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


def test_config_error_stops_the_unit_instead_of_a_restart_loop(tmp_path):
    """Exit status 2 (config error, its one line in the journal) must not be restarted: Restart=on-failure
    alone would loop on it until StartLimitBurst."""
    venv = _fake_venv(tmp_path)
    cfg = tmp_path / "c.yaml"
    cfg.write_text("{}\n")
    r = _run("--config", cfg, "--venv", venv, "--dry-run")
    assert r.returncode == 0, r.stderr
    lines = set(r.stdout.splitlines())
    assert "RestartPreventExitStatus=2" in lines and "Restart=on-failure" in lines
    assert {"StandardError=journal", "Environment=PYTHONUNBUFFERED=1"} <= lines  # the message reaches the journal
    assert "StateDirectory=precland" in lines  # record_dir: auto -> /var/lib/precland/records, created by systemd
    # ... and a config error really is exit status 2 from the binary the unit runs
    cfg.write_text("camera:\n  calibration: nosuchcam\n")
    r = subprocess.run([str(venv / "bin" / "precland"), "--config", str(cfg)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and str(cfg) in r.stderr and "camera.calibration" in r.stderr


def test_record_dir_is_passed_to_the_daemon_and_created(tmp_path):
    venv = _fake_venv(tmp_path)
    cfg = tmp_path / "vehicle.yaml"
    cfg.write_text("record_dir: null\n")  # the config says no records; --record-dir turns them on
    root = tmp_path / "root"
    rec = tmp_path / "var" / "records"
    r = _run("--config", cfg, "--venv", venv, "--prefix", root, "--record-dir", rec)
    assert r.returncode == 0, r.stderr
    unit = (root / "etc/systemd/system/precland.service").read_text()
    exec_line = next(l for l in unit.splitlines() if l.startswith("ExecStart="))
    argv = exec_line[len("ExecStart="):].split()
    assert argv[argv.index("--record-dir") + 1] == str(rec.resolve())
    made = root / rec.resolve().relative_to("/")
    assert made.is_dir()  # created under the prefix (ReadWritePaths= on a missing path fails the unit)
    # the daemon, given the unit's arguments, records there
    r = subprocess.run(argv + ["--check"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and f"flight records: {rec.resolve()}" in r.stdout, r.stdout + r.stderr


def test_config_failing_check_is_not_installed(tmp_path):
    venv = _fake_venv(tmp_path)
    cfg = tmp_path / "vehicle.yaml"
    cfg.write_text("contrl_hz: 50\n")
    root = tmp_path / "root"
    r = _run("--config", cfg, "--venv", venv, "--prefix", root, "--record-dir", tmp_path / "rec")
    assert r.returncode == 2
    assert "contrl_hz" in r.stderr and "unknown key" in r.stderr and str(cfg.resolve()) in r.stderr
    assert not root.exists() and not (tmp_path / "rec").exists()
    r = _run("--config", cfg, "--venv", venv, "--dry-run")
    assert r.returncode == 2 and r.stdout == ""


def test_enable_with_prefix_is_refused_not_ignored(tmp_path):
    venv = _fake_venv(tmp_path)
    cfg = tmp_path / "c.yaml"
    cfg.write_text("{}\n")
    root = tmp_path / "root"
    r = _run("--config", cfg, "--venv", venv, "--prefix", root, "--enable")
    assert r.returncode == 2 and "--enable" in r.stderr and f"systemctl --root={root} enable precland" in r.stderr
    assert not root.exists()
