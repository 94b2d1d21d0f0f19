"""Everything the daemon loads at start-up, loaded before any link is opened.

``precland --check`` and ``python -m companion`` both call :func:`prepare`, so
a config that passes ``--check`` starts, and one that would not start fails
``--check`` with the same one line (config file, key, what was expected),
exit status 2.  What it loads, in order:

- the signing key file (``signing_key``: mode 0600, 32 bytes raw / hex / base64);
- the camera model: a ``config/cameras`` name or file, or a bare OpenCV / ROS
  calibration with the mount keys ``camera.R_q_c_rows`` / ``camera.p_q_c_m``
  (T_C^Q, thesis (4.12));
- the pad layout (``camera.pad``) and, with a camera source, the pad tracker
  built from both (the daemon's camera thread runs this very object);
- the lander config (``lander``: name, path or inline) and the landing core
  built from it for the configured autopilot (both flavours for ``auto``);
- the flight-record directory (``record_dir``): created at start-up, only
  checked to be creatable by ``--check`` (which writes nothing).

Not required: that a camera device (``/dev/videoN``) or a serial port exists
now.  The camera thread re-opens a missing camera every second and a USB
camera may enumerate after the unit starts, so its absence is a note, not an
error; link URLs are checked for form only (opening them is start-up's job
and fails with exit status 1 naming the URL).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from config.loader import ConfigError

from .config import RECORD_DIR_AUTO, CompanionConfig, record_dir_path


@dataclass(frozen=True)
class Prepared:
    """What :func:`prepare` loaded, handed to the daemon so it loads nothing twice."""

    cfg: CompanionConfig
    signing_key: bytes | None
    tracker: Any  # vision.PadTracker with a camera source, else None
    record_dir: Path | None  # None: records off
    notes: tuple[str, ...] = ()  # worth knowing, not errors (a camera device absent right now)


def _within(source: str, key: str, err: Exception) -> ConfigError:
    """An error from a file the config names, worded under the config's own file and key."""
    if isinstance(err, ConfigError):
        if err.source == source:
            return err
        if not err.source:
            return ConfigError(source, err.key or key, err.expected)
    return ConfigError(source, key, str(err))


def camera_configured(cfg: CompanionConfig) -> bool:
    return cfg.camera.source.strip().lower() not in ("", "none")


def prepare(cfg: CompanionConfig, source: str, *, create_record_dir: bool) -> Prepared:
    """Load and validate everything start-up needs; ConfigError (naming ``source`` and the key) if not."""
    from . import vision_glue

    notes: list[str] = []
    key = None
    if cfg.signing_key:
        from .signing import SigningKeyError, load_key

        try:
            key = load_key(cfg.signing_key)
        except SigningKeyError as err:
            raise ConfigError(source, "signing_key", str(err)) from None

    # The camera model and pad are checked even with camera.source: none (the file is wrong
    # either way); the tracker is only built for a source.
    try:
        model, extr = vision_glue.load_camera_model(cfg)
    except (ConfigError, ValueError, OSError) as err:
        raise _within(source, "camera.calibration", err) from None
    try:
        layout = vision_glue.load_pad(cfg)
    except (ConfigError, ValueError, OSError) as err:
        raise _within(source, "camera.pad", err) from None
    tracker = None
    if camera_configured(cfg):
        import vision

        try:
            tracker = vision.PadTracker(model, layout, None, extr.R_q_c, extr.p_q_c_m)
        except (ConfigError, ValueError) as err:
            raise _within(source, "camera", err) from None
        dev = cfg.camera.source.strip()
        if dev.startswith("/dev/") and not os.path.exists(dev):
            notes.append(f"camera.source {dev} is not present now; the camera thread opens it when it appears "
                         "(landings are refused until it delivers frames)")

    _check_lander(cfg, source)
    rec = _record_dir(cfg, source, create=create_record_dir)
    return Prepared(cfg, key, tracker, rec, tuple(notes))


def _check_lander(cfg: CompanionConfig, source: str) -> None:
    from guidance.lander import Lander

    from .session import load_lander_cfg

    try:
        lcfg = load_lander_cfg(cfg, source=source)
    except ConfigError as err:
        raise _within(source, "lander", err) from None
    flavours = ("px4", "ardupilot") if cfg.autopilot == "auto" else (cfg.autopilot,)
    for flavour in flavours:  # the core the first heartbeat builds: its own checks run now
        try:
            Lander(lcfg, autopilot=flavour)  # type: ignore[arg-type]
        except (ConfigError, ValueError) as err:
            raise _within(source, "lander", err) from None


def _record_dir(cfg: CompanionConfig, source: str, *, create: bool) -> Path | None:
    path = record_dir_path(cfg)
    if path is None:
        return None
    what = f"{path} (record_dir: auto)" if cfg.record_dir == RECORD_DIR_AUTO else str(path)
    off = "; set record_dir: null (or --record-dir none) to fly without flight records"
    if create:
        try:
            path.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise ConfigError(source, "record_dir", f"cannot create {what} ({err.strerror or err}){off}") from None
    if path.exists():
        if not path.is_dir():
            raise ConfigError(source, "record_dir", f"{what} is not a directory{off}")
        if not os.access(path, os.W_OK | os.X_OK):
            raise ConfigError(source, "record_dir", f"{what} is not writable by this user{off}")
        return path
    parent = path.parent  # --check: would start-up be able to create it?
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir() or not os.access(parent, os.W_OK | os.X_OK):
        raise ConfigError(source, "record_dir", f"cannot create {what}: {parent} is not a writable directory{off}")
    return path
