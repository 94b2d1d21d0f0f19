"""Configuration of the companion daemon (``python -m companion --config FILE``).

Frozen dataclasses loaded with :mod:`config.loader`: every key has a default,
a range and a unit, and a bad file stops start-up with one line naming the
file and the key (exit status 2).  ``config/sitl-px4.yaml`` and
``config/sitl-ardupilot.yaml`` are the SITL presets that find
``python -m sitl`` on loopback with no other flag; ``config/examples/`` holds
vehicle configs (serial link, V4L2 camera, calibration, signing, records).

Relative paths in a file resolve against the file's directory
(:func:`load_companion_config`).  Flight records are on unless
``record_dir: null``: ``auto`` (the default) is :func:`default_record_dir`.
What the keys name (camera model, pad, lander, key file, record directory) is
loaded and checked by :mod:`companion.preflight`.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Literal, Mapping, Optional

from config.loader import CONFIG_DIR, ConfigError, from_dict, load_yaml, param

from .sensor_mode import SensorConfig
from .transport import parse_url


RECORD_DIR_AUTO = "auto"


@dataclass(frozen=True)
class LinksConfig:
    """MAVLink links, MAVSDK-like URLs (see :func:`companion.transport.parse_url`)."""

    autopilot: str = param("udpin://0.0.0.0:14540", doc="link to the autopilot (serial on a vehicle)")
    gcs: str | None = param(None, doc="optional direct GCS link; normally the autopilot routes the GCS to us")

    def __post_init__(self) -> None:
        for name in ("autopilot", "gcs"):
            url = getattr(self, name)
            if url is None:
                continue
            try:
                parse_url(url)
            except ValueError as err:
                raise ConfigError("", f"links.{name}", str(err)) from None


@dataclass(frozen=True)
class IdentityConfig:
    """Our MAVLink identity and who we talk to."""

    system_id: int = param(1, min=1, max=255, doc="the vehicle's system id (a companion shares it)")
    component_id: int = param(191, min=1, max=255, doc="MAV_COMP_ID_ONBOARD_COMPUTER = 191")
    autopilot_system_id: int = param(1, min=1, max=255)
    autopilot_component_id: int = param(1, min=1, max=255)
    gcs_system_ids: tuple[int, ...] = param(
        (255,), doc="system ids whose commands (land, abort) we obey; a command from any other system is "
                    "refused (COMMAND_ACK DENIED) and counted.  255 = QGroundControl / MAVProxy / Mission Planner "
                    "(ArduPilot's SYSID_MYGCS default); components of our own system are always obeyed")

    def __post_init__(self) -> None:
        bad = [s for s in self.gcs_system_ids if not (isinstance(s, int) and 1 <= s <= 255)]
        if bad or not self.gcs_system_ids:
            raise ConfigError("", "identity.gcs_system_ids",
                              f"expected a non-empty list of system ids 1..255, got {list(self.gcs_system_ids)}")


@dataclass(frozen=True)
class StreamsConfig:
    """Rates asked of the autopilot with MAV_CMD_SET_MESSAGE_INTERVAL (0 = do not ask)."""

    attitude_quaternion_hz: float = param(100.0, min=0.0, max=500.0, unit="Hz")
    highres_imu_hz: float = param(50.0, min=0.0, max=500.0, unit="Hz")
    global_position_int_hz: float = param(20.0, min=0.0, max=100.0, unit="Hz")
    local_position_ned_hz: float = param(0.0, min=0.0, max=100.0, unit="Hz")
    altitude_hz: float = param(20.0, min=0.0, max=100.0, unit="Hz")
    distance_sensor_hz: float = param(20.0, min=0.0, max=100.0, unit="Hz")
    extended_sys_state_hz: float = param(5.0, min=0.0, max=100.0, unit="Hz", doc="the autopilot's landed state: touchdown evidence")
    check_after_s: float = param(3.0, min=0.5, max=60.0, unit="s", doc="when to check the streams arrive")
    min_fraction: float = param(0.5, min=0.0, max=1.0, doc="a stream is OK above this fraction of its rate")


@dataclass(frozen=True)
class TimesyncConfig:
    """TIMESYNC with the autopilot (see :mod:`companion.timesync`)."""

    request_hz: float = param(10.0, min=0.2, max=50.0, unit="Hz")
    max_rtt_s: float = param(0.05, min=0.001, max=2.0, unit="s", doc="samples with a longer round trip are discarded")
    min_samples: int = param(5, min=2, max=1000, doc="samples before the estimate may converge")
    converged_sigma_s: float = param(0.002, min=1e-5, max=0.5, unit="s", doc="offset 1-sigma to call it converged")
    reset_jump_s: float = param(1.0, min=0.01, max=1e6, unit="s", doc="an offset jump above this restarts the filter")


@dataclass(frozen=True)
class CameraConfig:
    """Where frames come from and what sees the pad.

    ``source``: ``none`` (no camera: landings are refused), ``sitl://HOST:PORT``
    (the sitl renderer's socket), a V4L2 device ``/dev/videoN``, a GStreamer
    pipeline string or a video file (OpenCV VideoCapture).
    """

    source: str = param("none", doc="none | sitl://HOST:PORT | /dev/videoN | GStreamer pipeline | video file")
    calibration: str = param("thesis65", doc="config/cameras NAME or a path (OpenCV / ROS YAML)")
    pad: str = param("default", doc="config/pads NAME or a path")
    fixed_delay_s: float = param(0.0, min=0.0, max=1.0, unit="s", doc="capture -> driver timestamp (4.13)")
    # T_C^Q (4.12) for a bare OpenCV / ROS calibration file, which carries no mount.  A
    # config/cameras file has its own; a calibration file without these is refused, since
    # a guessed mount would give a wrong relative position with no warning.
    R_q_c_rows: Optional[tuple[float, float, float, float, float, float, float, float, float]] = param(
        None, doc="camera -> body rotation, 9 values row by row (thesis: 0 -1 0 -1 0 0 0 0 -1)")
    p_q_c_m: Optional[tuple[float, float, float]] = param(None, unit="m", doc="camera position in the body frame (thesis: 0.06 0 -0.09)")
    max_age_s: float = param(0.25, min=0.01, max=5.0, unit="s", doc="frames older than this when read are skipped (backlog)")
    connect_timeout_s: float = param(5.0, min=0.1, max=120.0, unit="s")

    def __post_init__(self) -> None:
        if self.source.strip().startswith("sitl://"):
            try:
                parse_sitl_source(self.source)
            except ValueError as err:
                raise ConfigError("", "camera.source", str(err)) from None


def parse_sitl_source(source: str) -> tuple[str, int]:
    """``sitl://HOST:PORT`` -> (host, port); ``ValueError`` saying what is wrong (e.g. no port)."""
    src = source.strip()
    rest = src[len("sitl://"):]
    host, sep, port = rest.rpartition(":")
    if not sep or not port.isdigit() or not 1 <= int(port) <= 65535:
        raise ValueError(f"{src!r}: expected sitl://HOST:PORT with a port 1-65535 (the sitl renderer's socket, "
                         "e.g. sitl://127.0.0.1:5600)")
    return host.strip("[]") or "127.0.0.1", int(port)


@dataclass(frozen=True)
class TargetConfig:
    """The target vehicle that carries the pad and broadcasts its GPS."""

    system_id: int = param(2, min=1, max=255)
    source: Literal["GLOBAL_POSITION_INT", "FOLLOW_TARGET"] = param("GLOBAL_POSITION_INT")


@dataclass(frozen=True)
class StaleConfig:
    """Inputs older than these during a landing abort it to the autopilot's hold."""

    attitude_s: float = param(0.3, min=0.01, max=10.0, unit="s")
    nav_s: float = param(1.5, min=0.05, max=30.0, unit="s")
    target_gps_s: float = param(5.0, min=0.1, max=120.0, unit="s", doc="refuse a start without a fresher target fix")
    heartbeat_s: float = param(3.0, min=0.5, max=60.0, unit="s")


@dataclass(frozen=True)
class ArduPilotConfig:
    use_thrust: bool = param(True, doc="set GUID_OPTIONS bit 3 so thrust is thrust, not climb rate")
    max_climb_mps: float = param(2.5, min=0.1, max=20.0, unit="m/s", doc="climb rate at thrust 1 when read as climb rate")
    max_descent_mps: float = param(1.5, min=0.1, max=20.0, unit="m/s", doc="descent rate at thrust 0")
    max_guid_timeout_s: float | None = param(
        1.0, min=0.1, max=30.0, unit="s",
        doc="lower GUID_TIMEOUT to this if longer (PARAM_SET at connect): how long the autopilot flies our last "
            "attitude + thrust if this companion dies; ArduPilot's 3 s default can drop a descending vehicle "
            "hard; null = leave GUID_TIMEOUT alone")


@dataclass(frozen=True)
class CompanionConfig:
    links: LinksConfig = field(default_factory=LinksConfig)
    identity: IdentityConfig = field(default_factory=IdentityConfig)
    autopilot: Literal["auto", "px4", "ardupilot"] = param("auto", doc="flavour; auto = from the HEARTBEAT")
    mode: Literal["pilot", "sensor"] = param(
        "pilot", doc="pilot: precland flies the landing; sensor: LANDING_TARGET for the autopilot's own precland "
                     "(no setpoints, no mode changes; companion/sensor_mode.py)")
    sensor: SensorConfig = field(default_factory=SensorConfig)
    control_hz: float = param(50.0, min=5.0, max=400.0, unit="Hz")
    status_hz: float = param(5.0, min=0.2, max=50.0, unit="Hz", doc="NAMED_VALUE_FLOAT / DEBUG_VECT rate")
    streams: StreamsConfig = field(default_factory=StreamsConfig)
    timesync: TimesyncConfig = field(default_factory=TimesyncConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    target: TargetConfig = field(default_factory=TargetConfig)
    stale: StaleConfig = field(default_factory=StaleConfig)
    ardupilot: ArduPilotConfig = field(default_factory=ArduPilotConfig)
    signing_key: str | None = param(None, doc="MAVLink 2 signing key file (mode 0600); null = no signing")
    signing_state: str | None = param(RECORD_DIR_AUTO, doc="with signing on: the file keeping the signing timestamps "
                                      "across restarts (replays refused after a restart too); auto = "
                                      "<state directory>/signing-state.json (see default_state_dir); null (or none / off) = memory only")
    record_dir: str | None = param(RECORD_DIR_AUTO, doc="flight records (.tlog + .jsonl) per landing; auto = the "
                                   "state directory (see default_record_dir); null (or none / off) = no records")
    record_max_mb: float = param(1000.0, min=1.0, max=1e7, unit="MB",
                                 doc="records beyond this total size are deleted, oldest first")
    record_max_count: int = param(200, min=1, max=1_000_000, doc="at most this many records are kept, oldest deleted first")
    record_idle_s: float = param(300.0, min=10.0, max=86400.0, unit="s",
                                 doc="while idle, start a fresh core + record this often (idle-only records are deleted)")
    lander: str = param("lander", doc="config/NAME.yaml or a path; or an inline mapping in the YAML")
    log_level: Literal["debug", "info", "warning", "error"] = param("info")
    # Filled by load_companion_config from an inline ``lander:`` mapping (not a YAML key itself).
    lander_inline: dict[str, Any] | None = field(default=None, compare=False, repr=False, metadata={"internal": True}, init=False)


def load_companion_config(path: str | Path) -> CompanionConfig:
    """Load the daemon's YAML; ``lander:`` may be a name/path or an inline mapping.

    Relative paths in the file (``signing_key``, ``record_dir``, a calibration,
    pad or lander file) are taken relative to the file's own directory, not the
    current one (a unit started by systemd has another cwd than the shell
    that wrote the file), and stored resolved.  A calibration / pad / lander
    value that is neither a file there nor a shipped name is refused here.

    Raises :class:`config.loader.ConfigError` naming the file and the key.
    """
    src = str(path)
    data = load_yaml(path)
    inline = None
    if isinstance(data.get("lander"), dict):
        inline = data.pop("lander")
    try:
        cfg = from_dict(CompanionConfig, data, source=src)
    except ConfigError as err:
        if not err.source:  # raised from a nested __post_init__ before the source was known
            raise ConfigError(src, err.key, err.expected) from None
        raise
    cfg = _resolve_paths(cfg, Path(os.path.abspath(path)).parent, src, lander_given="lander" in data)
    if inline is not None:
        object.__setattr__(cfg, "lander_inline", inline)
    return cfg


def _resolve_paths(cfg: CompanionConfig, base: Path, src: str, *, lander_given: bool) -> CompanionConfig:
    cam = replace(cfg.camera,
                  calibration=resolve_name_or_path(cfg.camera.calibration, "cameras", base, src, "camera.calibration"),
                  pad=resolve_name_or_path(cfg.camera.pad, "pads", base, src, "camera.pad"))
    out = replace(cfg, camera=cam)
    if lander_given:
        out = replace(out, lander=resolve_name_or_path(cfg.lander, "", base, src, "lander"))
    if cfg.signing_key:
        out = replace(out, signing_key=str(_under(base, cfg.signing_key)))
    # "none" / "off" mean off, as on the command line: YAML reads them as strings, and a directory
    # literally named "none" beside the config (records written where nobody looks) is never meant.
    if _means_off(cfg.record_dir):
        out = replace(out, record_dir=None)
    elif cfg.record_dir and cfg.record_dir != RECORD_DIR_AUTO:
        out = replace(out, record_dir=str(_under(base, cfg.record_dir)))
    if _means_off(cfg.signing_state):
        out = replace(out, signing_state=None)
    elif cfg.signing_state and cfg.signing_state != RECORD_DIR_AUTO:
        out = replace(out, signing_state=str(_under(base, cfg.signing_state)))
    return out


def _means_off(value: str | None) -> bool:
    """``none`` / ``off`` (any case, quoted: YAML reads a bare ``off`` as a boolean, which the loader
    refuses with an error naming the key) for a path key: the feature off."""
    return isinstance(value, str) and value.strip().lower() in ("none", "off")


def _under(base: Path, value: str) -> Path:
    p = Path(value).expanduser()
    return p if p.is_absolute() else base / p


def resolve_name_or_path(value: str, subdir: str, base: Path, src: str, key: str) -> str:
    """A file relative to ``base`` (the config's directory) or absolute, else a name shipped in
    ``config/<subdir>``; neither -> ConfigError showing the resolved path and the shipped names."""
    p = _under(base, value)
    if p.is_file():
        return str(p)
    shipped = CONFIG_DIR / subdir if subdir else CONFIG_DIR
    plain = Path(value)
    if not plain.is_absolute() and len(plain.parts) == 1 and (
            (shipped / plain).is_file() or (shipped / f"{plain}.yaml").is_file()):
        return value  # a shipped name (config/<subdir>/NAME.yaml): kept as a name
    where = f"config/{subdir}/" if subdir else "config/"
    names = sorted(f.stem for f in shipped.glob("*.yaml")) if subdir else []
    known = f" (shipped: {', '.join(names)})" if names else ""
    kind = {"cameras": "camera calibration", "pads": "pad layout", "": "lander config"}.get(subdir, "file")
    if plain.is_absolute() or len(plain.parts) > 1 or plain.suffix in (".yaml", ".yml"):
        raise ConfigError(src, key, f"no such {kind} file {p}")
    raise ConfigError(src, key, f"no such {kind} {value!r}: no file {p} and no {where}{value}.yaml{known}")


def default_state_dir(env: Mapping[str, str] | None = None) -> Path:
    """The daemon's state directory: under systemd (``StateDirectory=precland``, which sets
    ``$STATE_DIRECTORY``) ``/var/lib/precland``; otherwise ``$XDG_STATE_HOME/precland``
    (``~/.local/state/precland``)."""
    env = os.environ if env is None else env
    state = env.get("STATE_DIRECTORY", "").split(":")[0]
    if state:
        return Path(state)
    xdg = env.get("XDG_STATE_HOME") or str(Path.home() / ".local" / "state")
    return Path(xdg) / "precland"


def default_record_dir(env: Mapping[str, str] | None = None) -> Path:
    """Where ``record_dir: auto`` puts records: ``<default_state_dir>/records``
    (``/var/lib/precland/records`` under systemd, else ``~/.local/state/precland/records``)."""
    return default_state_dir(env) / "records"


def signing_state_path(cfg: CompanionConfig) -> Path | None:
    """The signing-timestamp file of this config, or None (no signing, or ``signing_state: null``)."""
    if not cfg.signing_key or not cfg.signing_state:
        return None
    if cfg.signing_state == RECORD_DIR_AUTO:
        return default_state_dir() / "signing-state.json"
    return Path(cfg.signing_state)


def record_dir_path(cfg: CompanionConfig) -> Path | None:
    """The directory this config's flight records go to, or None when records are off."""
    if not cfg.record_dir:
        return None
    if cfg.record_dir == RECORD_DIR_AUTO:
        return default_record_dir()
    return Path(cfg.record_dir)


def with_overrides(cfg: CompanionConfig, **kw: Any) -> CompanionConfig:
    """Command-line overrides (``--autopilot-url`` ...) on a loaded config."""
    links = cfg.links
    if kw.get("autopilot_url"):
        links = replace(links, autopilot=kw["autopilot_url"])
    if kw.get("gcs_url"):
        links = replace(links, gcs=kw["gcs_url"])
    camera = cfg.camera
    if kw.get("camera"):
        camera = replace(camera, source=kw["camera"])
    out = replace(cfg, links=links, camera=camera)
    rec = kw.get("record_dir")
    if rec:  # "none" turns records off; a relative directory is relative to the current one (a shell argument)
        out = replace(out, record_dir=None if rec.strip().lower() == "none" else
                      (rec if rec == RECORD_DIR_AUTO else os.path.abspath(rec)))
    if cfg.lander_inline is not None:
        object.__setattr__(out, "lander_inline", cfg.lander_inline)
    return out
