"""Camera models: pinhole + OpenCV radial-tangential distortion (4.3)-(4.9) and OpenCV fisheye.

Pixel coordinates use OpenCV's convention: integer values are pixel centres
(the AprilTag library's are half a pixel off; see ``vision.detector``).

The same ``config/cameras/*.yaml`` files the simulator renders from are read
here (intrinsic and extrinsic keys only).  Calibrations from OpenCV YAML or
ROS camera_info files load through ``vision.calibration``.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, Sequence

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from config.camera_fov import focal_from_fov
from config.loader import ConfigError, from_dict, load_yaml, param, resolve

_INTRINSIC_KEYS = ("name", "model", "width_px", "height_px", "fx_px", "fy_px", "cx_px", "cy_px", "dist")
_ZERO3 = np.zeros(3)
_UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 40, 1e-10)


def _distort(d: Sequence[float], x: Any, y: Any) -> tuple[Any, Any]:
    """(4.5)-(4.7): the distorted normalized coordinates of normalized (x, y), floats or arrays alike,
    for the OpenCV coefficients ``d`` (k1, k2, p1, p2, k3[, k4, k5, k6])."""
    k1, k2, p1, p2, k3 = d[:5]
    r2 = x * x + y * y  # (4.5)
    radial = 1 + k1 * r2 + k2 * r2**2 + k3 * r2**3
    if len(d) >= 8:
        radial = radial / (1 + d[5] * r2 + d[6] * r2**2 + d[7] * r2**3)
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)  # (4.6)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y  # (4.7)
    return xd, yd


@dataclass(frozen=True)
class CameraModel:
    """Intrinsics of one camera.  ``dist``: pinhole ``[k1, k2, p1, p2(, k3(, k4, k5, k6))]``,
    fisheye ``[k1, k2, k3, k4]`` (Kannala-Brandt as in ``cv2.fisheye``)."""

    name: str = "camera"
    model: Literal["pinhole", "fisheye"] = "pinhole"
    width_px: int = param(752, min=1, max=16384, unit="px")
    height_px: int = param(480, min=1, max=16384, unit="px")
    fx_px: float = param(430.0, min=1e-3, unit="px")
    fy_px: float = param(430.0, min=1e-3, unit="px")
    cx_px: float = param(375.5, unit="px")
    cy_px: float = param(239.5, unit="px")
    dist: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        n = len(self.dist)
        if self.model == "pinhole" and n not in (0, 4, 5, 8):
            raise ValueError(f"dist: pinhole expects 0, 4, 5 or 8 coefficients, got {n}")
        if self.model == "fisheye" and n not in (0, 4):
            raise ValueError(f"dist: fisheye expects 0 or 4 coefficients, got {n}")

    @functools.cached_property
    def K(self) -> np.ndarray:
        k = np.array([[self.fx_px, 0.0, self.cx_px], [0.0, self.fy_px, self.cy_px], [0.0, 0.0, 1.0]])
        k.setflags(write=False)
        return k

    @functools.cached_property
    def D(self) -> np.ndarray:
        n = 4 if self.model == "fisheye" else 5
        d = np.zeros(max(n, len(self.dist)))
        d[: len(self.dist)] = self.dist
        d.setflags(write=False)
        return d

    # -- projection (4.3)-(4.9) -------------------------------------------------------------
    def project(self, p_c: np.ndarray) -> np.ndarray:
        """Points (N, 3) in C -> pixels (N, 2); NaN where the point cannot be imaged
        (behind a pinhole camera; beyond 180 deg off-axis for the fisheye)."""
        p = np.asarray(p_c, dtype=np.float64).reshape(-1, 3)
        if self.model == "pinhole":
            front = p[:, 2] > 1e-9
            if len(p) and front.all():  # the common case: OpenCV's C implementation of (4.3)-(4.9)
                img, _ = cv2.projectPoints(p, _ZERO3, _ZERO3, self.K, self.D)
                return img.reshape(-1, 2)
            out = np.full((len(p), 2), np.nan)
            if np.any(front):
                x = p[front, 0] / p[front, 2]  # (4.3)
                y = p[front, 1] / p[front, 2]  # (4.4)
                out[front] = self._distort_normalized(x, y)
            return out
        k = self.D
        r = np.hypot(p[:, 0], p[:, 1])
        th = np.arctan2(r, p[:, 2])  # works past 90 deg, unlike cv2.fisheye.projectPoints
        t2 = th * th
        thd = th * (1 + t2 * (k[0] + t2 * (k[1] + t2 * (k[2] + t2 * k[3]))))
        s = np.where(r > 1e-12, thd / np.maximum(r, 1e-12), 1.0 / np.maximum(p[:, 2], 1e-12))
        return np.stack([self.fx_px * p[:, 0] * s + self.cx_px, self.fy_px * p[:, 1] * s + self.cy_px], axis=1)

    def project_one(self, x_m: float, y_m: float, z_m: float) -> tuple[float, float]:
        """One point in C -> pixel (u, v), as :meth:`project` (NaN where it cannot be imaged).

        The per-frame callers (window, local scale) project one to three points: OpenCV's and
        numpy's per-call overhead (~20-60 us) is then most of the cost, so the pinhole model's
        (4.3)-(4.9) run here on Python floats, the same formula as :meth:`_distort_normalized`."""
        if self.model != "pinhole":
            u, v = self.project(np.array([[x_m, y_m, z_m]]))[0]
            return float(u), float(v)
        if not z_m > 1e-9:
            return math.nan, math.nan
        return self._distort_one(x_m / z_m, y_m / z_m)  # (4.3), (4.4)

    @functools.cached_property
    def _dist_coeffs(self) -> tuple[float, ...]:
        return tuple(float(c) for c in self.D)

    def _distort_one(self, x: float, y: float) -> tuple[float, float]:
        xd, yd = _distort(self._dist_coeffs, x, y)
        return self.fx_px * xd + self.cx_px, self.fy_px * yd + self.cy_px  # (4.8), (4.9)

    def _distort_normalized(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        xd, yd = _distort(self._dist_coeffs, x, y)
        return np.stack([self.fx_px * xd + self.cx_px, self.fy_px * yd + self.cy_px], axis=1)  # (4.8), (4.9)

    def undistort_points(self, uv: np.ndarray) -> np.ndarray:
        """Pixels (N, 2) -> undistorted normalized image coordinates (x/z, y/z), (N, 2).

        Fisheye pixels 90 deg or more off-axis have none: NaN."""
        pts = np.asarray(uv, dtype=np.float64).reshape(-1, 1, 2)
        if len(pts) == 0:
            return np.zeros((0, 2))
        if self.model == "pinhole":
            out = cv2.undistortPoints(pts, self.K, self.D, None, None, None, _UNDISTORT_CRITERIA)
            return out.reshape(-1, 2)
        # fisheye: invert theta_d(theta) by Newton; rays >= 90 deg off-axis have no normalized coordinates
        k = self.D
        xd = (pts[:, 0, 0] - self.cx_px) / self.fx_px
        yd = (pts[:, 0, 1] - self.cy_px) / self.fy_px
        rd = np.hypot(xd, yd)
        th = np.minimum(rd, 1.5)
        for _ in range(25):
            t2 = th * th
            f = th * (1 + t2 * (k[0] + t2 * (k[1] + t2 * (k[2] + t2 * k[3])))) - rd
            df = 1 + t2 * (3 * k[0] + t2 * (5 * k[1] + t2 * (7 * k[2] + t2 * 9 * k[3])))
            th = th - f / np.where(np.abs(df) > 1e-9, df, 1e-9)
        t2 = th * th
        ok = (np.abs(th * (1 + t2 * (k[0] + t2 * (k[1] + t2 * (k[2] + t2 * k[3])))) - rd) < 1e-9) & (th >= 0) & (th < np.pi / 2 - 1e-6)
        with np.errstate(divide="ignore", invalid="ignore"):
            s = np.where(rd > 1e-12, np.tan(th) / np.maximum(rd, 1e-12), 1.0)
        out = np.stack([xd * s, yd * s], axis=1)
        out[~ok] = np.nan
        return out

    def pixels_per_normalized_unit(self, xn: float, yn: float) -> float:
        """Local image scale (px per unit of normalized coordinate) at (xn, yn): sqrt|det J|."""
        if self.model == "pinhole" and not any(self.dist):
            return math.sqrt(self.fx_px * self.fy_px)  # (4.8)-(4.9) without distortion: J = diag(fx, fy)
        e = 1e-5
        if self.model == "pinhole":  # the same finite difference on floats (called once per frame)
            u0, v0 = self._distort_one(xn, yn)
            u1, v1 = self._distort_one(xn + e, yn)
            u2, v2 = self._distort_one(xn, yn + e)
            return math.sqrt(abs(((u1 - u0) / e) * ((v2 - v0) / e) - ((u2 - u0) / e) * ((v1 - v0) / e)))
        p = np.array([[xn, yn, 1.0], [xn + e, yn, 1.0], [xn, yn + e, 1.0]])
        uv = self.project(p)
        J = np.stack([(uv[1] - uv[0]) / e, (uv[2] - uv[0]) / e], axis=1)
        return float(np.sqrt(abs(np.linalg.det(J))))

    def pixels_per_normalized_unit_many(self, xy: np.ndarray) -> np.ndarray:
        """Vectorized :meth:`pixels_per_normalized_unit` for (N, 2) normalized points."""
        xy = np.asarray(xy, float).reshape(-1, 2)
        e = 1e-5
        n = len(xy)
        pts = np.ones((3 * n, 3))
        pts[:n, :2] = xy
        pts[n:2 * n, :2] = xy + [e, 0.0]
        pts[2 * n:, :2] = xy + [0.0, e]
        uv = self.project(pts)
        a = (uv[n:2 * n] - uv[:n]) / e
        b = (uv[2 * n:] - uv[:n]) / e
        return np.sqrt(np.abs(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]))

    def in_image(self, uv: np.ndarray, margin_px: float = 0.0) -> np.ndarray:
        uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
        return (
            np.isfinite(uv).all(axis=1)
            & (uv[:, 0] >= -0.5 + margin_px) & (uv[:, 0] <= self.width_px - 0.5 - margin_px)
            & (uv[:, 1] >= -0.5 + margin_px) & (uv[:, 1] <= self.height_px - 0.5 - margin_px)
        )


@dataclass(frozen=True, eq=False)
class Extrinsic:
    """T_C^Q (4.12): the camera's pose in the body frame Q."""

    R_q_c: Rotation
    p_q_c_m: np.ndarray


THESIS_EXTRINSIC = Extrinsic(
    R_q_c=Rotation.from_matrix(np.array([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])),
    p_q_c_m=np.array([0.06, 0.0, -0.09]),
)


def load_camera(name_or_path: str | Path) -> tuple[CameraModel, Extrinsic]:
    """Read a ``config/cameras`` file: (CameraModel, Extrinsic). ConfigError on any problem."""
    path = resolve(name_or_path, "cameras")
    src = str(path)
    data = focal_from_fov(load_yaml(path), src)
    cam = from_dict(CameraModel, {k: data[k] for k in _INTRINSIC_KEYS if k in data}, source=src)
    return cam, extrinsic_from_dict(data, src)


def extrinsic_from_dict(data: dict, source: str) -> Extrinsic:
    R_raw = data.get("R_q_c", None)
    t_raw = data.get("t_q_c_m", None)
    if R_raw is None:
        R = THESIS_EXTRINSIC.R_q_c
    else:
        try:
            M = np.asarray(R_raw, dtype=float).reshape(3, 3)
        except (TypeError, ValueError):
            raise ConfigError(source, "R_q_c", "expected 9 numbers (row-major 3x3 rotation)") from None
        if not np.all(np.isfinite(M)) or not np.allclose(M @ M.T, np.eye(3), atol=1e-6) or abs(np.linalg.det(M) - 1) > 1e-6:
            raise ConfigError(source, "R_q_c", "expected a proper rotation matrix (orthonormal, det +1)")
        R = Rotation.from_matrix(M)
    if t_raw is None:
        t = THESIS_EXTRINSIC.p_q_c_m.copy()
    else:
        try:
            t = np.asarray(t_raw, dtype=float).reshape(3)
        except (TypeError, ValueError):
            raise ConfigError(source, "t_q_c_m", "expected 3 numbers in metres") from None
        if not np.all(np.isfinite(t)):
            raise ConfigError(source, "t_q_c_m", "expected 3 finite numbers in metres")
    return Extrinsic(R_q_c=R, p_q_c_m=t)
