"""Scenario: everything that defines one simulated world, loaded from ``config/scenarios/*.yaml``.

A scenario names the vehicle (``config/vehicles/<vehicle>.yaml``), the camera and
pad (owned by the vision layer, carried here by name), the start state, the wind
(constant + Dryden, thesis 4.3.1), the target's motion, the sensor models
(thesis 2.19-2.25) and their rates, and optional faults (GPS glitch, vision
dropouts).  Every field has a sane default, so a scenario file lists only what
differs.

API::

    load_scenario(name_or_path) -> Scenario     # "thesis", "hover", or a path
    list_scenarios() -> list[str]               # names shipped in config/scenarios
    Scenario.with_overrides(**fields) -> Scenario

Rates are checked at load: every sensor rate and the attitude-controller rate
must divide the physics rate (so every reading falls on a physics substep and a
seed gives the same readings whatever step size a driver uses).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal, Optional

from config.loader import CONFIG_DIR, ConfigError, from_dict, load_yaml, load_yaml_extending, param, resolve, to_dict

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class StartConfig:
    """Where and how the vehicle starts.

    ``ground``: resting on the ground (or deck) at ``p_e_m`` x/y, disarmed.
    ``airborne``: at ``p_e_m`` (z = height above ground), level, with velocity ``v_e_mps``,
    motors spinning at hover thrust (the autopilot starts armed, holding).
    """

    mode: Literal["ground", "airborne"] = "ground"
    p_e_m: Vec3 = (0.0, 0.0, 0.0)
    v_e_mps: Vec3 = (0.0, 0.0, 0.0)
    yaw_deg: float = param(90.0, min=-360.0, max=360.0, unit="deg", doc="ENU yaw; 90 = facing north")


@dataclass(frozen=True)
class WindConfig:
    """Constant wind plus Dryden turbulence (MIL-F-8785C low altitude), thesis 4.3.1.

    Turbulence intensity follows MIL-F-8785C from the wind speed at 20 ft,
    ``w20_mps`` (0 disables gusts): sigma_w = 0.1 W20, sigma_u = sigma_v =
    sigma_w / (0.177 + 0.000823 h)^0.4 and the length scales from
    ``altitude_m`` (h in ft in the standard).  ``sigma_uvw_mps`` /
    ``length_uvw_m`` override them.  ``airspeed_mps`` is the mean speed that
    carries the frozen turbulence past the vehicle (default: |base| but >= 1 m/s).
    ``base_e_mps`` is the wind at ``shear_ref_height_m`` when ``shear_z0_m`` is set.
    """

    base_e_mps: Vec3 = (0.0, 0.0, 0.0)
    w20_mps: float = param(0.0, min=0.0, max=40.0, unit="m/s")
    altitude_m: float = param(10.0, min=1.0, max=300.0, unit="m")
    sigma_uvw_mps: Optional[Vec3] = None
    length_uvw_m: Optional[Vec3] = None
    airspeed_mps: Optional[float] = param(None, min=0.1, max=100.0, unit="m/s")
    # optional log-law shear of the base wind near the ground: u(h) = u_ref ln(h/z0) / ln(h_ref/z0)
    # (z0 ~ 0.03 m grass, 0.0002 m open water); None = the same wind at every height, as the thesis
    shear_z0_m: Optional[float] = param(None, min=1e-5, max=2.0, unit="m")
    shear_ref_height_m: float = param(10.0, min=1.0, max=300.0, unit="m")


@dataclass(frozen=True)
class TargetGpsConfig:
    """The target vehicle's own GPS (thesis 2.23): decaying random-walk bias + white noise."""

    rate_hz: float = param(10.0, min=0.5, max=50.0, unit="Hz")
    noise_m: float = param(0.3, min=0.0, max=20.0, unit="m")
    vel_noise_mps: float = param(0.1, min=0.0, max=10.0, unit="m/s")
    bias_sigma_m: Vec3 = (2.0, 2.0, 3.0)
    bias_tau_s: float = param(120.0, min=1.0, max=1e6, unit="s")


@dataclass(frozen=True)
class TargetConfig:
    """The vehicle carrying the pad, and its scripted motion.

    ``stationary``; ``straight`` (heading, speed); ``arc`` (constant speed and
    turn rate: the thesis simulation); ``arc_then_straight`` (arc for
    ``arc_duration_s``, then straight on: the thesis's indoor UGV);
    ``ship`` (straight + heave / roll / pitch sinusoids).  Heading is ENU yaw in
    degrees (0 = east, 90 = north).  The pad centre sits ``deck_height_m`` above
    the target's reference point, on a flat square deck ``deck_size_m`` wide
    (or the rectangle ``deck_m`` in the pad frame, which need not be centred on the pad).
    """

    motion: Literal["stationary", "straight", "arc", "arc_then_straight", "ship",
                    "weave", "accel_brake", "stop_and_go", "zigzag", "random"] = "stationary"
    p0_e_m: Vec3 = (0.0, 0.0, 0.0)
    heading_deg: float = param(0.0, min=-360.0, max=360.0, unit="deg")
    speed_mps: float = param(0.0, min=0.0, max=40.0, unit="m/s")
    turn_rate_dps: float = param(0.0, min=-90.0, max=90.0, unit="deg/s")
    arc_duration_s: float = param(10.0, min=0.0, max=1e5, unit="s")
    deck_height_m: float = param(0.3, min=0.0, max=30.0, unit="m")
    deck_size_m: float = param(1.0, min=0.1, max=50.0, unit="m")
    # the deck as a rectangle in the pad frame [x_min, x_max, y_min, y_max] (m), e.g. a pad
    # file's deck_m so that the physical deck is the rendered one; None = square deck_size_m
    deck_m: Optional[tuple[float, float, float, float]] = None
    heave_amp_m: float = param(0.0, min=0.0, max=10.0, unit="m")
    heave_period_s: float = param(8.0, min=0.5, max=100.0, unit="s")
    roll_amp_deg: float = param(0.0, min=0.0, max=30.0, unit="deg")
    roll_period_s: float = param(10.0, min=0.5, max=100.0, unit="s")
    pitch_amp_deg: float = param(0.0, min=0.0, max=30.0, unit="deg")
    pitch_period_s: float = param(7.0, min=0.5, max=100.0, unit="s")
    # manoeuvres (sitl/manoeuvres.py): what cars and boats do
    weave_amp_m: float = param(0.0, min=0.0, max=50.0, unit="m", doc="weave: lateral amplitude A (peak accel A (2 pi/T)^2)")
    weave_period_s: float = param(12.0, min=1.0, max=600.0, unit="s", doc="weave: period T")
    manoeuvre_t_s: float = param(20.0, min=0.0, max=1e5, unit="s", doc="accel_brake / stop_and_go / zigzag: first change")
    accel_mps2: float = param(1.0, min=0.01, max=10.0, unit="m/s^2", doc="accel_brake / stop_and_go: |along-track accel|")
    speed2_mps: float = param(0.0, min=0.0, max=40.0, unit="m/s", doc="accel_brake: the other speed of the cycle")
    hold_s: float = param(6.0, min=0.0, max=1e4, unit="s", doc="accel_brake / stop_and_go: time at each cruise speed")
    stop_s: float = param(4.0, min=0.0, max=1e4, unit="s", doc="stop_and_go: time standing")
    zigzag_deg: float = param(0.0, min=0.0, max=90.0, unit="deg", doc="zigzag: heading step either side of heading_deg")
    zigzag_period_s: float = param(8.0, min=0.5, max=1e4, unit="s", doc="zigzag: time between heading steps")
    random_accel_sigma_mps2: float = param(0.3, min=0.0, max=10.0, unit="m/s^2", doc="random: OU acceleration std per axis")
    random_accel_tau_s: float = param(3.0, min=0.05, max=600.0, unit="s", doc="random: OU correlation time")
    random_speed_tau_s: float = param(6.0, min=0.5, max=1e4, unit="s", doc="random: pull of the velocity back to nominal")
    horizon_s: float = param(600.0, min=1.0, max=1e5, unit="s", doc="manoeuvres are tabulated this far, then straight on")
    gps: TargetGpsConfig = field(default_factory=TargetGpsConfig)


@dataclass(frozen=True)
class ImuConfig:
    """Accelerometer (2.19) and gyroscope (2.20)-(2.21), sampled together."""

    rate_hz: float = param(250.0, min=10.0, max=2000.0, unit="Hz")
    accel_noise_mps2: float = param(0.05, min=0.0, max=10.0, unit="m/s^2")
    gyro_noise_radps: float = param(0.005, min=0.0, max=1.0, unit="rad/s")
    gyro_bias_sigma_radps: float = param(0.002, min=0.0, max=1.0, unit="rad/s", doc="stationary std")
    gyro_bias_tau_s: float = param(300.0, min=1.0, max=1e6, unit="s")
    # Issue 12 mismatch: what calibration leaves behind.  A constant accelerometer bias (IMU axes),
    # and the IMU board mounted rotated from the body (thrust) axes by (roll, pitch, yaw) deg: the
    # autopilot levels the IMU, so its attitude estimate -- what ATTITUDE reports and what it flies
    # -- is off the true body attitude by that rotation (a "tilt estimate 1-2 deg off").
    accel_bias_mps2: Vec3 = (0.0, 0.0, 0.0)
    mount_error_deg: Vec3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class MagConfig:
    """Magnetometer yaw (2.22) with a decaying random-walk bias."""

    rate_hz: float = param(50.0, min=1.0, max=500.0, unit="Hz")
    noise_rad: float = param(0.02, min=0.0, max=1.0, unit="rad")
    bias_sigma_rad: float = param(0.1, min=0.0, max=1.0, unit="rad")
    bias_tau_s: float = param(600.0, min=1.0, max=1e6, unit="s")


@dataclass(frozen=True)
class GpsConfig:
    """Vehicle GPS (2.23): bias walks to about 5 m (thesis 4.3.1).

    ``delay_s``: receiver latency; a fix stamped t describes the vehicle at t - delay_s
    (0 as in the thesis; real receivers ~0.1-0.2 s, PX4's EKF2_GPS_DELAY).
    """

    rate_hz: float = param(10.0, min=1.0, max=50.0, unit="Hz")
    noise_m: float = param(0.3, min=0.0, max=20.0, unit="m")
    vel_noise_mps: float = param(0.1, min=0.0, max=10.0, unit="m/s")
    bias_sigma_m: Vec3 = (2.0, 2.0, 3.0)
    bias_tau_s: float = param(120.0, min=1.0, max=1e6, unit="s")
    delay_s: float = param(0.0, min=0.0, max=1.0, unit="s")


@dataclass(frozen=True)
class BaroConfig:
    """Barometer (2.24): altitude with a drifting bias."""

    rate_hz: float = param(50.0, min=1.0, max=500.0, unit="Hz")
    noise_m: float = param(0.1, min=0.0, max=10.0, unit="m")
    bias_sigma_m: float = param(0.5, min=0.0, max=50.0, unit="m")
    bias_tau_s: float = param(300.0, min=1.0, max=1e6, unit="s")
    airspeed_error_coeff: float = param(0.0, min=0.0, max=2.0, doc="static-port error: -k v_air^2 / 2g")


@dataclass(frozen=True)
class RangeConfig:
    """Downward sonar / rangefinder (2.25): unbiased, but drops pings and reads short.

    Measures along body -z from the vehicle's centre of gravity to the first
    surface (pad deck or ground).  Closer than ``min_m`` reads ``min_m`` (as a
    MaxBotix does); beyond ``max_m`` or on a dropout there is no echo (None).
    """

    rate_hz: float = param(20.0, min=1.0, max=200.0, unit="Hz")
    noise_m: float = param(0.02, min=0.0, max=1.0, unit="m")
    min_m: float = param(0.2, min=0.0, max=5.0, unit="m")
    max_m: float = param(7.0, min=0.5, max=100.0, unit="m")
    dropout_prob: float = param(0.05, min=0.0, max=1.0)
    false_short_prob: float = param(0.02, min=0.0, max=1.0)


@dataclass(frozen=True)
class SensorsConfig:
    imu: ImuConfig = field(default_factory=ImuConfig)
    mag: MagConfig = field(default_factory=MagConfig)
    gps: GpsConfig = field(default_factory=GpsConfig)
    baro: BaroConfig = field(default_factory=BaroConfig)
    range: RangeConfig = field(default_factory=RangeConfig)


@dataclass(frozen=True)
class DisturbanceConfig:
    """Gaussian disturbance force D_E and torque D_Q of (2.5)-(2.6), per axis std, redrawn each physics step."""

    force_sigma_n: float = param(0.0, min=0.0, max=100.0, unit="N")
    torque_sigma_nm: float = param(0.0, min=0.0, max=10.0, unit="N m")


@dataclass(frozen=True)
class GpsGlitch:
    """A step of ``offset_e_m`` added to the vehicle GPS from ``t_s`` for ``duration_s`` (None = for good)."""

    t_s: float = param(30.0, min=0.0, unit="s")
    offset_e_m: Vec3 = (20.0, 0.0, 0.0)
    duration_s: Optional[float] = param(None, min=0.0, unit="s")


@dataclass(frozen=True)
class VehicleScale:
    """The simulated airframe as it really is, against its config file (issue 12 mismatch rows).

    The Lander flies on what the user configured (``config/vehicles/<vehicle>.yaml`` through the
    lander config); these scale the simulated truth only: mass (and inertia with it), every drag
    coefficient, and the autopilot's attitude-loop time constant (1 / ``att_p_rp``; 2.0 = a loop
    twice as slow).
    """

    mass: float = param(1.0, min=0.2, max=5.0)
    drag: float = param(1.0, min=0.0, max=10.0)
    attitude_tau: float = param(1.0, min=0.2, max=5.0)


@dataclass(frozen=True)
class Scenario:
    """One simulated world.  Loaded with :func:`load_scenario`."""

    name: str = "unnamed"
    description: str = ""
    vehicle: str = "pelican"
    camera: str = "thesis65"
    pad: str = "default"
    # A second, decoy pad drawn by sitl's real-time camera beside the real one (same deck plane,
    # moving with it): a pad config name whose tag ids the companion's layout does not have, and its
    # origin (x, y) in the real pad's frame M, m.  None = no decoy (the rendering is unchanged).
    decoy_pad: Optional[str] = None
    decoy_offset_m: tuple[float, float] = (0.0, 2.5)
    # The decoy is an impostor: it repeats the real pad's tag ids, printed at other sizes (the fault
    # matrix's impostor_tags case; the companion must reject those sightings, never land on them).
    decoy_same_ids: bool = False
    camera_rate_hz: float = param(20.0, min=1.0, max=200.0, unit="Hz")
    camera_delay_s: float = param(0.05, min=0.0, max=2.0, unit="s")
    camera_delay_jitter_s: float = param(0.005, min=0.0, max=1.0, unit="s")
    # Capture-stamp error: a frame exposed at t is stamped t + offset + jitter * N(0, 1) (what a
    # badly known camera delay does; "-0.02" = every stamp 20 ms early).  Applied where the camera
    # stamps frames: the harness's lockstep camera and sitl's real-time camera stream.
    camera_stamp_offset_s: float = param(0.0, min=-0.5, max=0.5, unit="s")
    camera_stamp_jitter_s: float = param(0.0, min=0.0, max=0.2, unit="s")
    # The camera as really mounted, against its config: (roll, pitch, yaw) deg about the camera's
    # configured axes, applied to the world's camera only (the tracker keeps the configured extrinsic).
    camera_mount_error_deg: Vec3 = (0.0, 0.0, 0.0)
    vehicle_scale: VehicleScale = field(default_factory=VehicleScale)
    target_sysid: int = param(2, min=1, max=255)
    origin_lat_deg: float = param(47.3977, min=-90.0, max=90.0, unit="deg")
    origin_lon_deg: float = param(8.5456, min=-180.0, max=180.0, unit="deg")
    origin_alt_m: float = param(488.0, min=-500.0, max=9000.0, unit="m")
    physics_rate_hz: float = param(500.0, min=100.0, max=5000.0, unit="Hz")
    attitude_rate_hz: float = param(250.0, min=50.0, max=2000.0, unit="Hz")
    duration_s: float = param(300.0, min=1.0, max=1e5, unit="s")
    gravity_mps2: float = param(9.80665, min=1.0, max=30.0, unit="m/s^2")
    start: StartConfig = field(default_factory=StartConfig)
    wind: WindConfig = field(default_factory=WindConfig)
    target: TargetConfig = field(default_factory=TargetConfig)
    sensors: SensorsConfig = field(default_factory=SensorsConfig)
    disturbance: DisturbanceConfig = field(default_factory=DisturbanceConfig)
    gps_glitch: Optional[GpsGlitch] = None
    vision_dropouts: tuple[tuple[float, float], ...] = ()

    def __post_init__(self) -> None:
        phys = self.physics_rate_hz
        rates = {
            "attitude_rate_hz": self.attitude_rate_hz,
            "sensors.imu.rate_hz": self.sensors.imu.rate_hz,
            "sensors.mag.rate_hz": self.sensors.mag.rate_hz,
            "sensors.gps.rate_hz": self.sensors.gps.rate_hz,
            "sensors.baro.rate_hz": self.sensors.baro.rate_hz,
            "sensors.range.rate_hz": self.sensors.range.rate_hz,
            "target.gps.rate_hz": self.target.gps.rate_hz,
        }
        for key, r in rates.items():
            ratio = phys / r
            if r > phys or abs(ratio - round(ratio)) > 1e-9 * ratio:
                raise ValueError(
                    f"{key} = {r:g} Hz must divide physics_rate_hz = {phys:g} Hz "
                    f"(physics rate / sensor rate must be a whole number)"
                )
        dm = self.target.deck_m
        if dm is not None and not (dm[0] <= 0.0 <= dm[1] and dm[2] <= 0.0 <= dm[3]):
            raise ValueError(f"target.deck_m = {list(dm)} must contain the pad centre (x_min <= 0 <= x_max, y_min <= 0 <= y_max)")
        tg = self.target
        if tg.motion in ("accel_brake", "stop_and_go"):
            lo = 0.0 if tg.motion == "stop_and_go" else tg.speed2_mps
            stand = tg.stop_s if tg.motion == "stop_and_go" else tg.hold_s
            if abs(tg.speed_mps - lo) < 1e-9 and tg.hold_s + stand <= 0.0:
                raise ValueError(f"target.motion {tg.motion}: the cycle has zero length (speeds equal and no hold)")
            if tg.hold_s + stand <= 0.0 and abs(tg.speed_mps - lo) / tg.accel_mps2 < 0.05:
                raise ValueError(f"target.motion {tg.motion}: cycle shorter than 0.1 s (hold_s / stop_s / speeds)")
        if tg.motion == "zigzag" and (tg.zigzag_deg > 0.0) and abs(tg.turn_rate_dps) < 1e-6:
            raise ValueError("target.motion zigzag: turn_rate_dps must be non-zero when zigzag_deg > 0")
        for i, d in enumerate(self.vision_dropouts):
            if d[0] < 0 or d[1] < 0:
                raise ValueError(f"vision_dropouts[{i}] = {list(d)}: expected [t_start_s >= 0, duration_s >= 0]")

    def with_overrides(self, **changes: object) -> "Scenario":
        """A copy with top-level fields replaced (validated again)."""
        return dataclasses.replace(self, **changes)

    def with_settings(self, settings: dict[str, object], source: str = "<overrides>") -> "Scenario":
        """A copy with dotted keys replaced, fully validated, e.g. for campaign grids::

            sc.with_settings({"target.speed_mps": 5.0, "wind.base_e_mps": [10, 0, 0]})

        Raises ConfigError naming the key, as a bad file would.
        """
        data = to_dict(self)
        for dotted, value in settings.items():
            node = data
            parts = dotted.split(".")
            for i, part in enumerate(parts[:-1]):
                nxt = node.get(part) if isinstance(node, dict) else None
                if nxt is None and isinstance(node, dict) and part in node:
                    nxt = node[part] = {}  # an optional sub-mapping (e.g. gps_glitch) being set
                if not isinstance(nxt, dict):
                    raise ConfigError(source, ".".join(parts[: i + 1]), "not a mapping in Scenario")
                node = nxt
            node[parts[-1]] = value
        return from_dict(Scenario, data, source=source)

    def substeps(self, rate_hz: float) -> int:
        """Physics substeps per period of a component running at ``rate_hz``."""
        return int(round(self.physics_rate_hz / rate_hz))


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Scenario by name (``config/scenarios/<name>.yaml``) or path; ConfigError if bad.

    ``name`` defaults to the file's stem when the file does not set it.  A file may start with
    ``extends: <scenario>`` and list only what differs (merged section by section).
    """
    path = resolve(name_or_path, "scenarios")
    if not path.exists():
        raise ConfigError(
            str(name_or_path), "", f"no such scenario (known: {', '.join(list_scenarios())})"
        )
    # ``extends: thesis`` (a scenario name or path): the file lists only what differs from that
    # world.  The name is the file's own (or its stem), never inherited from the base.
    data = load_yaml_extending(path, "scenarios")
    if "name" not in load_yaml(path):
        data["name"] = path.stem
    return from_dict(Scenario, data, source=str(path))


def list_scenarios() -> list[str]:
    """Names of the scenarios shipped in ``config/scenarios``."""
    return sorted(p.stem for p in (CONFIG_DIR / "scenarios").glob("*.yaml"))
