"""Gains and thresholds of the landing core (defaults: thesis Table 4.1 and section 4.3.1).

Every field is a :func:`config.loader.param` so ``config/lander.yaml`` (or any
user file) is validated on load: ``load_lander_config(path)``.

Units: SI; gains act on errors in metres (or m/s) and give accelerations in
m/s^2, as the thesis's controllers (3.8)-(3.17) do.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from config.loader import from_dict, load_yaml_extending, param, resolve
from estimation.height import HeightEstimatorConfig
from estimation.inertial import TargetCvConfig
from estimation.relative import RelativeEstimatorConfig


@dataclass(frozen=True)
class VehicleModel:
    """What the core must know of the airframe: mass, drag (2.13), thrust map (4.1), tilt limits."""

    mass_kg: float = param(1.6, min=0.05, max=50.0, unit="kg", doc="vehicle mass m")
    drag_coeff_q: tuple[float, float, float] = param(
        (0.10, 0.10, 0.15), unit="N/(m/s)^2", doc="parasitic drag mu^t per body axis (2.13)"
    )
    max_tilt_deg: float = param(30.0, min=1.0, max=60.0, unit="deg", doc="tilt limit of the inversion (3.1)-(3.2)")
    max_accel_mps2: float = param(6.0, min=0.1, max=30.0, unit="m/s^2", doc="horizontal acceleration command limit")
    # Thrust map (4.1): u_z = a*c^2 + b*c + k0 [N] for command c in 0..1.  Only its SHAPE is
    # used: the scale is fixed online by the hover-thrust estimate (any vehicle, any autopilot).
    thrust_map_a: float = param(23.133, unit="N", doc="(4.1) quadratic coefficient")
    thrust_map_b: float = param(21.646, unit="N", doc="(4.1) linear coefficient")
    thrust_map_c: float = param(-0.492, unit="N", doc="(4.1) constant")
    thrust_map: Literal["quadratic", "linear"] = param(
        "linear", doc="'quadratic' = shape of (4.1); 'linear' = thrust proportional to command (PX4/ArduPilot hover-thrust scaling)"
    )
    hover_thrust_init: float = param(0.5, min=0.05, max=0.95, doc="initial hover thrust guess (normalized)")
    hover_thrust_tau_s: float = param(2.0, min=0.05, max=60.0, unit="s", doc="hover-thrust estimator time constant")
    thrust_min: float = param(0.05, min=0.0, max=0.5, doc="normalized thrust floor while airborne")
    thrust_max: float = param(0.95, min=0.5, max=1.0, doc="normalized thrust ceiling")


@dataclass(frozen=True)
class RendezvousParams:
    """Rendezvous (3.4)-(3.10), Table 4.1 gains, section 4.3.1 thresholds."""

    v_m_mps: float = param(6.0, min=0.1, max=40.0, unit="m/s", doc="programmed approach speed v_m")
    recompute_period_s: float = param(5.0, min=0.1, max=120.0, unit="s", doc="rendezvous point recomputation period")
    recompute_min_shift_m: float = param(5.0, min=0.0, max=1000.0, unit="m", doc="adopt a new point only if it moved more")
    handover_radius_m: float = param(15.0, min=0.5, max=1000.0, unit="m", doc="go to acquisition inside this GPS distance")
    min_time_to_go_s: float = param(2.0, min=0.0, max=120.0, unit="s", doc="go to acquisition below this time to rendezvous")
    k_at_i: float = param(0.04, min=0.0, max=10.0, doc="K_at,i (3.8)")
    k_at_d: float = param(0.3, min=0.0, max=10.0, doc="K_at,d (3.8)")
    k_ct_p: float = param(0.2, min=0.0, max=10.0, doc="K_ct,p (3.9)")
    k_ct_i: float = param(0.04, min=0.0, max=10.0, doc="K_ct,i (3.9)")
    k_ct_d: float = param(0.4, min=0.0, max=10.0, doc="K_ct,d (3.9)")
    integrator_limit_mps2: float = param(3.0, min=0.0, max=30.0, unit="m/s^2", doc="anti-windup bound on K_i * integral")
    integrate_below_mps: float = param(1.5, min=0.0, max=100.0, unit="m/s", doc="integrate the along-track speed error only while below")
    adapt_speed: bool = param(True, doc="fly faster than v_m when the target is faster than v_m - speed_margin_mps (guidance/envelope.py)")
    speed_margin_mps: float = param(2.0, min=0.0, max=20.0, unit="m/s", doc="adapted v_m = target speed + this margin")
    max_airspeed_fraction: float = param(0.9, min=0.1, max=1.0, doc="adapted v_m needs at most this share of the airframe's steady airspeed, unless that share cannot match the target (then all of it: guidance.envelope.approach_cap_mps)")


@dataclass(frozen=True)
class AcquisitionParams:
    """Acquisition (3.11)-(3.14) and the search pattern."""

    k_e_p: float = param(0.2, min=0.0, max=10.0, doc="K_E,p (3.12)")
    k_e_i: float = param(0.15, min=0.0, max=10.0, doc="K_E,i (3.12)")
    k_e_d: float = param(0.85, min=0.0, max=10.0, doc="K_E,d (3.12)")
    integrator_limit_mps2: float = param(3.0, min=0.0, max=30.0, unit="m/s^2", doc="anti-windup bound on K_i * integral")
    integrate_below_m: float = param(3.0, min=0.0, max=1000.0, unit="m", doc="integrate only while |e_E| is below (anti-windup)")
    search_pattern: Literal["expanding_square", "spiral", "none"] = param("expanding_square")
    search_after_s: float = param(4.0, min=0.0, max=300.0, unit="s", doc="start searching when the pad is unseen this long near the GPS target")
    search_start_radius_m: float = param(4.0, min=0.0, max=100.0, unit="m", doc="'near the GPS target' for starting the search")
    search_speed_mps: float = param(1.5, min=0.1, max=20.0, unit="m/s", doc="speed of the search reference about the target")
    search_spacing_m: float = param(0.0, min=0.0, max=100.0, unit="m", doc="leg spacing; 0 = 70 % of the camera footprint")
    search_max_radius_m: float = param(15.0, min=1.0, max=500.0, unit="m", doc="restart the pattern beyond this")
    camera_fov_deg: float = param(65.0, min=5.0, max=200.0, unit="deg", doc="camera field of view (footprint of the search)")
    rendezvous_again_m: float = param(30.0, min=1.0, max=10000.0, unit="m", doc="fall back to rendezvous if the target gets this far")


@dataclass(frozen=True)
class TrackingParams:
    """Relative tracking (3.16)-(3.18), descent, blind final, loss handling."""

    k_r_p: float = param(0.6, min=0.0, max=20.0, doc="K_r,p (3.16)")
    k_r_i: float = param(0.3, min=0.0, max=20.0, doc="K_r,i (3.16)")
    k_r_d: float = param(0.85, min=0.0, max=20.0, doc="K_r,d (3.16)")
    integrator_limit_mps2: float = param(3.0, min=0.0, max=30.0, unit="m/s^2", doc="anti-windup bound on K_i * integral")
    integrate_below_m: float = param(0.5, min=0.0, max=100.0, unit="m", doc="integrate only while |e_r| is below (anti-windup)")
    descent_rate_mps: float = param(0.4, min=0.01, max=5.0, unit="m/s", doc="height-command ramp rate of the descent")
    descent_error_m: float = param(0.30, min=0.01, max=10.0, unit="m", doc="ramp the descent only while |horizontal error| is below")
    low_height_m: float = param(1.5, min=0.0, max=50.0, unit="m", doc="below this height the tighter descent threshold applies")
    descent_error_low_m: float = param(0.30, min=0.01, max=10.0, unit="m", doc="descent threshold below low_height_m (above the blind height; FINAL never freezes)")
    descent_patience_s: float = param(0.0, min=0.0, max=600.0, unit="s", doc="0 = freeze as the thesis; else the threshold grows by 100 % per this many seconds frozen (no endless stall)")
    blind_height_m: float = param(0.8, min=0.0, max=10.0, unit="m", doc="below this height the pad leaves the view: final descent on prediction")
    final_descent_rate_mps: float = param(0.4, min=0.01, max=5.0, unit="m/s", doc="descent rate in FINAL")
    low_descent_rate_mps: float = param(0.0, min=0.0, max=3.0, unit="m/s", doc="below low_height_m (DESCENT and FINAL): descend at this rate, then flare to touchdown_rate_mps (guidance/descent_profile.py); 0 = off (descent_rate_mps, then final_descent_rate_mps: thesis)")
    touchdown_rate_mps: float = param(0.3, min=0.05, max=2.0, unit="m/s", doc="the flare's descent rate at touchdown_height_m (with low_descent_rate_mps > 0)")
    flare_gain_per_s: float = param(2.0, min=0.2, max=20.0, unit="1/s", doc="the flare's gain k: v = touchdown_rate_mps + k (h - touchdown_height_m), at most low_descent_rate_mps; its start is (low_descent_rate_mps - touchdown_rate_mps) / k above touchdown_height_m")
    touchdown_height_m: float = param(0.08, min=0.0, max=1.0, unit="m", doc="predicted height above the pad that counts as touched down")
    final_timeout_s: float = param(6.0, min=0.1, max=60.0, unit="s", doc="FINAL longer than this without touchdown -> re-acquire")
    loss_timeout_s: float = param(1.5, min=0.05, max=30.0, unit="s", doc="back to acquisition after this long without the pad")
    lost_low_height_m: float = param(2.0, min=0.0, max=50.0, unit="m", doc="a loss below this height counts as 'lost low'")
    reacquire_height_m: float = param(5.0, min=0.5, max=100.0, unit="m", doc="climb here to re-acquire after a low loss")
    max_retries: int = param(3, min=0, max=100, doc="low-loss retries before aborting")
    tracking_height_m: float = param(10.0, min=0.5, max=200.0, unit="m", doc="height held while aligning before the descent")
    # -- issue 11: manoeuvring targets (defaults = the logic before it) ------------------------------
    accel_feedforward: float = param(0.0, min=0.0, max=2.0, doc="share of the estimated target acceleration (relative filter's acceleration state, Q0) fed forward beside the drag feed-forward (3.18); 0 = thesis")
    descent_gate: Literal["error", "contact"] = param("error", doc="'error': below low_height_m descend while the current error < descent_error_low_m (relaxed by descent_patience_s); 'contact': while the error PREDICTED AT CONTACT < contact_error_m, never relaxed")
    contact_error_m: float = param(0.10, min=0.005, max=2.0, unit="m", doc="'contact' gate: largest predicted horizontal error at contact to keep descending / to go blind")
    contact_horizon_s: float = param(0.5, min=0.0, max=10.0, unit="s", doc="'contact' gate: the error is predicted min(time to contact, this) ahead with the relative state (P_r + V_r T + a T^2/2)")
    contact_sigma_k: float = param(0.0, min=0.0, max=5.0, doc="'contact' gate: add this many horizontal position stds of the estimate")
    derivative_lpf_tau_s: float = param(0.0, min=0.0, max=2.0, unit="s", doc="first-order low-pass on the relative velocity of the D term (3.16) and on the fed-forward target acceleration; 0 = the raw estimate (thesis)")
    descent_fix_max_age_s: float = param(0.0, min=0.0, max=10.0, unit="s", doc="DESCENT ramps down, and FINAL starts, only while the last pad fix is at most this old; 0 = no such rule (thesis: the descent continues blind until the pad counts as lost, loss_timeout_s)")
    # -- the last metre (issues 11 and 12): go around instead of landing off the deck; touchdown on
    # contact evidence, never on the predicted height alone (defaults = the thesis's logic) -------------
    go_around_error_m: float = param(0.0, min=0.0, max=5.0, unit="m", doc="in FINAL: climb back (go around) when the estimated horizontal error + go_around_sigma_k sigma exceeds this; 0 = never (thesis: the blind descent always continues)")
    go_around_sigma_k: float = param(0.0, min=0.0, max=5.0, doc="go-around test: add this many horizontal position stds of the estimate (its own predicted drift while blind)")
    go_around_climb_m: float = param(1.0, min=0.1, max=20.0, unit="m", doc="a go-around climbs to max(height, blind_height_m) + this and re-aligns there, the pad back in view")
    final_view_floor_m: float = param(0.0, min=0.0, max=5.0, unit="m", doc="in FINAL above this height (the pad's lowest steady view, with margin: docs/vision.md) a pad fix older than descent_fix_max_age_s (0.3 s if that is 0) means the pad left a view that should still hold it: the vehicle is off the pad (a target braking or turning under it), so go around instead of descending on the prediction; 0 = never (thesis: blind to the deck)")
    deck_edge_m: float = param(0.0, min=0.0, max=50.0, unit="m", doc="in FINAL: go around when the rangefinder (tilt-corrected) puts the surface under the vehicle more than this below the pad (reading > estimated height above the pad + this) on every reading for 0.15 s: the vehicle is past the deck's edge, or the deck left from under it; 0 = never. Evidence only over a deck raised more than this (a car roof, a ship); a pad on the ground gives none")
    touchdown_confirm: Literal["predicted", "contact"] = param("predicted", doc="'predicted': touched down at the predicted height touchdown_height_m (thesis); 'contact': only on contact evidence (the vehicle stops descending while commanded down, or the rangefinder at its minimum), never motors off on the prediction alone")
    touchdown_stall_s: float = param(0.5, min=0.05, max=5.0, unit="s", doc="'contact': the height command below the vehicle yet the height above the pad not changing (|dh| < 0.05 m/s) for this long, below 0.5 m, is contact")
    touchdown_miss_m: float = param(0.25, min=0.05, max=5.0, unit="m", doc="'contact': predicted height this far below touchdown_height_m without contact = no deck where predicted: go around")
    impact_dv_mps: float = param(0.0, min=0.0, max=5.0, unit="m/s", doc="'contact': in FINAL (and in DESCENT, to enter FINAL at once), commanded down, the rangefinder at its minimum (rangefinder_contact_max_m): an impact -- the accelerometer's body-z specific force above what the thrust command makes, integrated over 0.2 s -- of at least this is contact (guidance/impact.py; a vehicle levelled by the deck in a strong wind lifts off before it could stall); 0 = never")
    rangefinder_contact_max_m: float = param(0.3, min=0.0, max=2.0, unit="m", doc="'contact': a rangefinder whose minimum reading is at most this counts as contact evidence when it reads its minimum (3 readings in a row, with the predicted height within 5 cm of touchdown_height_m); a sensor with a higher minimum cannot tell contact")
    view_offset_fraction: float = param(0.0, min=0.0, max=1.0, doc="hold P_r at this share of h*tan(wind lean) so a body-fixed camera keeps the pad in view (guidance/view.py); 0 = above the pad (thesis)")
    view_offset_max_m: float = param(6.0, min=0.0, max=50.0, unit="m", doc="longest such offset")
    view_offset_free_deg: float = param(6.0, min=0.0, max=60.0, unit="deg", doc="lean left uncompensated by the view offset (the pad stays this far off the optical axis)")

    def __post_init__(self) -> None:
        # A go-around below the error the vehicle may go blind with would climb back, re-align to
        # the same error, go blind, and go around again until the retry limit aborts the landing.
        if self.go_around_error_m > 0.0:
            if self.descent_gate != "contact":
                raise ValueError("go_around_error_m needs descent_gate 'contact': with the 'error' gate the blind "
                                 "final starts whatever the error (and patience relaxes it), so a go-around would "
                                 "repeat until the retry limit aborts")
            blind_ok = self.contact_error_m
            if self.go_around_error_m <= blind_ok:
                raise ValueError(f"go_around_error_m {self.go_around_error_m:g} m must exceed the error the blind final "
                                 f"may start with ({blind_ok:g} m, descent_gate {self.descent_gate!r}): it would go around "
                                 "at once, again and again")
        # A view floor at or above the height FINAL starts at would never apply: refuse it, not ignore it.
        if self.final_view_floor_m > 0.0 and self.final_view_floor_m >= self.blind_height_m:
            raise ValueError(f"final_view_floor_m {self.final_view_floor_m:g} m must be below blind_height_m "
                             f"{self.blind_height_m:g} m (FINAL starts there, so the rule would never apply)")


@dataclass(frozen=True)
class HeightParams:
    """Height control (3.26)."""

    k_z_p: float = param(1.2, min=0.0, max=50.0, doc="K_z,p (3.26), per s^2")
    k_z_i: float = param(0.3, min=0.0, max=50.0, doc="K_z,i (3.26), per s^3")
    k_z_d: float = param(1.8, min=0.0, max=50.0, doc="K_z,d (3.26), per s")
    integrator_limit_mps2: float = param(2.0, min=0.0, max=20.0, unit="m/s^2")
    max_up_accel_mps2: float = param(4.0, min=0.1, max=30.0, unit="m/s^2")
    max_down_accel_mps2: float = param(4.0, min=0.1, max=9.8, unit="m/s^2")
    cruise_height_m: float = param(0.0, min=0.0, max=500.0, unit="m", doc="height of rendezvous / acquisition above home; 0 = hold the altitude at start")
    max_climb_rate_mps: float = param(2.5, min=0.1, max=20.0, unit="m/s", doc="ArduPilot climb-rate scale (thrust 1.0 = this up)")
    max_descent_rate_mps: float = param(2.5, min=0.1, max=20.0, unit="m/s", doc="ArduPilot climb-rate scale (thrust 0.0 = this down)")
    climb_rate_gain: float = param(1.0, min=0.0, max=20.0, unit="1/s", doc="climb-rate output = command ramp + gain * height error")


@dataclass(frozen=True)
class AbortParams:
    safe_height_m: float = param(10.0, min=1.0, max=500.0, unit="m", doc="abort: climb to at least this height above home")
    hold_s: float = param(3.0, min=0.0, max=600.0, unit="s", doc="hold at the safe height this long, then hand back")
    k_p: float = param(0.5, min=0.0, max=20.0, doc="position-hold P gain during the abort hold")
    k_d: float = param(1.2, min=0.0, max=20.0, doc="position-hold D gain during the abort hold")


@dataclass(frozen=True)
class WindParams:
    """Wind estimate from the accelerometer for the drag feed-forward (guidance/wind.py).

    The thesis used the ground speed in (3.3) for want of a wind estimate;
    ``enabled: false`` reproduces that.
    """

    enabled: bool = True
    tau_s: float = param(3.0, min=0.05, max=120.0, unit="s", doc="low-pass time constant of the wind estimate")
    max_wind_mps: float = param(25.0, min=1.0, max=100.0, unit="m/s", doc="reject estimates above this")


@dataclass(frozen=True)
class FeasibilityParams:
    """Fail fast when the target or the wind is beyond the airframe (guidance/feasibility.py)."""

    enabled: bool = True
    airspeed_fraction: float = param(1.0, min=0.1, max=2.0, doc="abort when riding with the target needs more than this share of the steady airspeed at the tilt limit")
    tau_s: float = param(2.0, min=0.05, max=60.0, unit="s", doc="low-pass of the target velocity")
    wind_tau_s: float = param(15.0, min=0.05, max=600.0, unit="s", doc="low-pass of the wind estimate: the mean wind decides, not a gust")
    hold_s: float = param(5.0, min=0.0, max=600.0, unit="s", doc="abort only when infeasible continuously this long (not a GPS spike)")
    up_margin_mps2: float = param(4.0, min=0.0, max=30.0, unit="m/s^2", doc="vertical acceleration kept for the height loop when the thrust ceiling limits the tilt")


@dataclass(frozen=True)
class StartParams:
    stale_attitude_s: float = param(0.5, min=0.01, max=10.0, unit="s", doc="attitude older than this -> cannot start / abort")
    stale_nav_s: float = param(1.5, min=0.01, max=30.0, unit="s", doc="vehicle nav older than this -> cannot start / abort")
    stale_target_s: float = param(3.0, min=0.01, max=60.0, unit="s", doc="target GPS older than this -> cannot start / abort")


@dataclass(frozen=True)
class LanderConfig:
    vehicle: VehicleModel = field(default_factory=VehicleModel)
    rendezvous: RendezvousParams = field(default_factory=RendezvousParams)
    acquisition: AcquisitionParams = field(default_factory=AcquisitionParams)
    tracking: TrackingParams = field(default_factory=TrackingParams)
    height: HeightParams = field(default_factory=HeightParams)
    abort: AbortParams = field(default_factory=AbortParams)
    start: StartParams = field(default_factory=StartParams)
    wind: WindParams = field(default_factory=WindParams)
    feasibility: FeasibilityParams = field(default_factory=FeasibilityParams)
    relative: RelativeEstimatorConfig = field(default_factory=RelativeEstimatorConfig)
    target_filter: TargetCvConfig = field(default_factory=TargetCvConfig)
    height_filter: HeightEstimatorConfig = field(default_factory=HeightEstimatorConfig)
    #: Height above the pad in the relative stages: the (3.20)-(3.25) filter (camera + sonar + baro)
    #: or the relative estimator's z alone.
    height_source: Literal["height_filter", "relative"] = "height_filter"


def load_lander_config(name_or_path: str | Path = "lander") -> LanderConfig:
    """``config/lander.yaml`` by default; a name under config/ or a path otherwise.

    A file may start with ``extends: lander_tuned`` (any lander file) and list only what differs:
    e.g. an airframe's ``vehicle:`` section over shared gains (config/lander_light500.yaml).
    """
    path = resolve(name_or_path)
    return from_dict(LanderConfig, load_yaml_extending(path), source=str(path))
