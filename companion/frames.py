"""The one place where MAVLink's NED / FRD meets precland's ENU / FLU.

MAVLink (and both autopilots) use north-east-down for the world and
forward-right-down for the body; the thesis (2.1) and all of precland use
east-north-up and forward-left-up.  Convert here, at the MAVLink boundary,
and nowhere else.  Also: geodetic <-> local ENU about a reference point.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

# Both are their own inverse (permutation / reflection, symmetric, orthogonal).
_M_ENU_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
_M_FLU_FRD = np.diag([1.0, -1.0, -1.0])
R_ENU_NED = Rotation.from_matrix(_M_ENU_NED)
R_FLU_FRD = Rotation.from_matrix(_M_FLU_FRD)

WGS84_A_M = 6378137.0
WGS84_E2 = 6.69437999014e-3


_SIGN_ENU_NED = np.array([1.0, 1.0, -1.0])  # built once: these run for every telemetry message
_SIGN_FLU_FRD = np.array([1.0, -1.0, -1.0])
_SIGN_ENU_NED.setflags(write=False)
_SIGN_FLU_FRD.setflags(write=False)


def ned_to_enu(v_ned: np.ndarray) -> np.ndarray:
    """World vector(s) NED -> ENU (last axis of length 3)."""
    v = np.asarray(v_ned, dtype=float)
    return v[..., [1, 0, 2]] * _SIGN_ENU_NED


enu_to_ned = ned_to_enu  # the same permutation both ways


def frd_to_flu(v_frd: np.ndarray) -> np.ndarray:
    """Body vector(s) FRD -> FLU (also body rates)."""
    v = np.asarray(v_frd, dtype=float)
    return v * _SIGN_FLU_FRD


flu_to_frd = frd_to_flu


def quat_wxyz_to_rotation(q_wxyz: "np.ndarray | tuple[float, float, float, float] | list[float]") -> Rotation:
    w, x, y, z = (float(c) for c in q_wxyz)
    return Rotation.from_quat([x, y, z, w])


def rotation_to_quat_wxyz(r: Rotation) -> list[float]:
    x, y, z, w = r.as_quat()
    if w < 0:  # one hemisphere, so messages compare cleanly
        w, x, y, z = -w, -x, -y, -z
    return [float(w), float(x), float(y), float(z)]


def R_ned_frd_to_R_enu_flu(R_ned_frd: Rotation) -> Rotation:
    """Attitude as MAVLink sends it (body FRD -> world NED) to precland's R_e_q."""
    return R_ENU_NED * R_ned_frd * R_FLU_FRD


def R_enu_flu_to_R_ned_frd(R_e_q: Rotation) -> Rotation:
    return R_ENU_NED * R_e_q * R_FLU_FRD


# The same two fixed rotations as quaternions (x, y, z, w): ENU<->NED is a half turn about
# (1, 1, 0)/sqrt 2, FLU<->FRD a half turn about x.  The per-message conversions below compose
# them with plain float arithmetic: scipy's Rotation costs ~50 us per product, and the
# daemon converts every ATTITUDE_QUATERNION (100 Hz) and every setpoint (issue 13's CPU budget).
_S = math.sqrt(0.5)
_Q_ENU_NED = (_S, _S, 0.0, 0.0)
_Q_FLU_FRD = (1.0, 0.0, 0.0, 0.0)


def _qmul(a: tuple[float, float, float, float], b: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
    """Hamilton product of (x, y, z, w) quaternions: the rotation ``a * b`` (b first, as scipy)."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz)


def mavlink_quat_to_R_e_q(q_wxyz: "np.ndarray | tuple[float, ...] | list[float]") -> Rotation:
    """ATTITUDE_QUATERNION / SET_ATTITUDE_TARGET ``q`` (w, x, y, z; FRD->NED) -> R_e_q
    (= ``R_ned_frd_to_R_enu_flu(quat_wxyz_to_rotation(q))``, one scipy call instead of three)."""
    w, x, y, z = (float(c) for c in q_wxyz)
    return Rotation.from_quat(_qmul(_qmul(_Q_ENU_NED, (x, y, z, w)), _Q_FLU_FRD))


def R_e_q_to_mavlink_quat(R_e_q: Rotation) -> list[float]:
    """R_e_q -> MAVLink ``q`` (w, x, y, z; FRD->NED), w >= 0
    (= ``rotation_to_quat_wxyz(R_enu_flu_to_R_ned_frd(R_e_q))``)."""
    qx, qy, qz, qw = (float(c) for c in R_e_q.as_quat())
    x, y, z, w = _qmul(_qmul(_Q_ENU_NED, (qx, qy, qz, qw)), _Q_FLU_FRD)
    if w < 0:  # one hemisphere, so messages compare cleanly
        w, x, y, z = -w, -x, -y, -z
    return [w, x, y, z]


def yaw_ned_to_enu(yaw_ned_rad: float) -> float:
    """Heading clockwise from north -> yaw counter-clockwise from east, wrapped to (-pi, pi]."""
    return wrap_pi(math.pi / 2.0 - yaw_ned_rad)


yaw_enu_to_ned = yaw_ned_to_enu  # the map is its own inverse


def wrap_pi(a: float) -> float:
    """Angle wrapped to (-pi, pi]."""
    w = math.fmod(a + math.pi, 2.0 * math.pi)
    if w <= 0.0:
        w += 2.0 * math.pi
    return w - math.pi


@dataclass(frozen=True)
class GeoRef:
    """A local tangent plane at (lat, lon, alt): small-area geodetic <-> ENU.

    Uses the WGS-84 radii of curvature at the reference; error is below 1 cm
    within a few km, far below GPS noise.
    """

    lat_deg: float
    lon_deg: float
    alt_m: float = 0.0

    def _radii(self) -> tuple[float, float]:
        lat = math.radians(self.lat_deg)
        s = math.sin(lat)
        d = 1.0 - WGS84_E2 * s * s
        r_n = WGS84_A_M / math.sqrt(d)  # prime vertical
        r_m = WGS84_A_M * (1.0 - WGS84_E2) / d**1.5  # meridian
        return r_n, r_m

    def to_enu(self, lat_deg: float, lon_deg: float, alt_m: float) -> np.ndarray:
        r_n, r_m = self._radii()
        d_lat = math.radians(lat_deg - self.lat_deg)
        d_lon = math.radians(lon_deg - self.lon_deg)
        east = d_lon * r_n * math.cos(math.radians(self.lat_deg))
        north = d_lat * r_m
        return np.array([east, north, alt_m - self.alt_m])

    def to_geodetic(self, p_e_m: np.ndarray) -> tuple[float, float, float]:
        r_n, r_m = self._radii()
        e, n, u = (float(c) for c in p_e_m)
        lat = self.lat_deg + math.degrees(n / r_m)
        lon = self.lon_deg + math.degrees(e / (r_n * math.cos(math.radians(self.lat_deg))))
        return lat, lon, self.alt_m + u
