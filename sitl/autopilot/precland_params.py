"""Parameters of the autopilots' own precision landing, named after the firmware's (stock defaults).

Field names are the real parameter names in lower case, so ``PARAM_SET PLND_LAG`` maps to
``plnd.plnd_lag`` (sitl/mavlink_face.py builds its table from these fields).  Sources:
PX4 ``src/modules/navigator/precland_params.c`` and
``src/modules/landing_target_estimator/landing_target_estimator_params.c``;
ArduPilot ``libraries/AC_PrecLand/AC_PrecLand.cpp`` (``var_info``) and ArduCopter's
``Parameters.cpp`` (LAND_ALT_LOW).  Units as in the firmware except where a field name says so.
"""

from __future__ import annotations

from dataclasses import dataclass

from config.loader import param


@dataclass(frozen=True)
class Px4PrecLandParams:
    """PX4 navigator precland (PLD_*) + landing_target_estimator (LTEST_*) + the two MPC_* it reads."""

    pld_btout: float = param(5.0, min=0.0, max=50.0, unit="s", doc="PLD_BTOUT: target lost after this without a measurement")
    pld_hacc_rad: float = param(0.2, min=0.0, max=10.0, unit="m", doc="PLD_HACC_RAD: start descending within this (x and y)")
    pld_fappr_alt: float = param(0.1, min=0.0, max=10.0, unit="m", doc="PLD_FAPPR_ALT: final approach (no xy) below this")
    pld_srch_alt: float = param(10.0, min=0.0, max=100.0, unit="m", doc="PLD_SRCH_ALT: search altitude above home")
    pld_srch_tout: float = param(10.0, min=0.0, max=100.0, unit="s", doc="PLD_SRCH_TOUT: search time before fallback")
    pld_max_srch: int = param(3, min=0, max=100, doc="PLD_MAX_SRCH: searches allowed after losing the target")
    ltest_mode: int = param(0, min=0, max=1, doc="LTEST_MODE: 0 moving, 1 stationary (is_static; EKF2 aiding only)")
    ltest_acc_unc: float = param(10.0, min=0.01, max=1000.0, unit="(m/s^2)^2", doc="LTEST_ACC_UNC")
    ltest_meas_unc: float = param(0.005, min=1e-6, max=10.0, unit="tan(rad)^2", doc="LTEST_MEAS_UNC")
    ltest_pos_unc_in: float = param(0.1, min=0.001, max=100.0, unit="m^2", doc="LTEST_POS_UNC_IN")
    ltest_vel_unc_in: float = param(0.1, min=0.001, max=100.0, unit="(m/s)^2", doc="LTEST_VEL_UNC_IN")
    ltest_scale_x: float = param(1.0, min=0.01, max=100.0, doc="LTEST_SCALE_X")
    ltest_scale_y: float = param(1.0, min=0.01, max=100.0, doc="LTEST_SCALE_Y")
    ltest_sens_rot: int = param(2, min=0, max=7, doc="LTEST_SENS_ROT: IRLOCK yaw k*45 deg (stock 2 = 90 deg)")
    mpc_xy_cruise: float = param(5.0, min=0.1, max=30.0, unit="m/s", doc="MPC_XY_CRUISE: precland's setpoint slew speed")
    mpc_acc_hor: float = param(3.0, min=0.1, max=30.0, unit="m/s^2", doc="MPC_ACC_HOR: precland's setpoint slew acceleration")
    nav_acc_rad: float = param(2.0, min=0.05, max=200.0, unit="m", doc="NAV_ACC_RAD: 'start point reached' radius")


@dataclass(frozen=True)
class PlndParams:
    """ArduPilot AC_PrecLand (PLND_*) + the LAND mode parameters its descent uses."""

    plnd_enabled: int = param(0, min=0, max=1, doc="PLND_ENABLED (stock 0: precision landing off)")
    plnd_type: int = param(0, min=0, max=4, doc="PLND_TYPE: 1 = companion computer (MAVLink LANDING_TARGET)")
    plnd_est_type: int = param(1, min=0, max=1, doc="PLND_EST_TYPE: 0 raw sensor, 1 Kalman filter")
    plnd_acc_p_nse: float = param(2.5, min=0.5, max=5.0, unit="m/s^2", doc="PLND_ACC_P_NSE: KF accelerometer noise")
    plnd_lag: float = param(0.02, min=0.02, max=0.25, unit="s", doc="PLND_LAG: sensor lag (inertial history length)")
    plnd_xy_dist_max: float = param(2.5, min=0.0, max=10.0, unit="m", doc="PLND_XY_DIST_MAX: no descent while farther")
    plnd_strict: int = param(1, min=0, max=2, doc="PLND_STRICT: 0 land vertically, 1 retry, 2 hover")
    plnd_ret_max: int = param(4, min=0, max=10, doc="PLND_RET_MAX: landing retries")
    plnd_timeout: float = param(4.0, min=0.0, max=20.0, unit="s", doc="PLND_TIMEOUT: descend this long after a loss before retrying")
    plnd_ret_behave: int = param(0, min=0, max=1, doc="PLND_RET_BEHAVE: 0 last vehicle position at detection, 1 last target position")
    plnd_alt_min: float = param(0.75, min=0.0, max=5.0, unit="m", doc="PLND_ALT_MIN: below, keep landing if lost")
    plnd_alt_max: float = param(8.0, min=0.0, max=50.0, unit="m", doc="PLND_ALT_MAX: above, no retry (rangefinder)")
    plnd_options: int = param(0, min=0, max=7, doc="PLND_OPTIONS: bit 0 moving target, bit 2 keep high speed in final descent")
    land_alt_low: float = param(10.0, min=1.0, max=100.0, unit="m", doc="LAND_ALT_LOW (1000 cm): LAND_SPEED below this")
