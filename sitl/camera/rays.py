"""Per-pixel viewing rays and point projection for the simulated camera.

A small duplicate of the projection in ``vision/camera_model.py`` (sitl may
not import vision): pinhole with OpenCV radial-tangential distortion
(4.3)-(4.9) via OpenCV itself, and the OpenCV (Kannala-Brandt) fisheye model
written out so that rays beyond 90 degrees off-axis work.
Pixel coordinates follow OpenCV: integer values are pixel centres.
"""

from __future__ import annotations

import cv2
import numpy as np

from .config import CameraConfig


def pixel_rays(cam: CameraConfig, u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rays (..., 3) in the camera frame C through pixel coordinates (u, v); plus a validity mask.

    Pinhole rays have z = 1; fisheye rays are unit vectors.
    """
    shape = np.shape(u)
    pts = np.stack([np.ravel(u), np.ravel(v)], axis=-1).astype(np.float64)
    if cam.model == "pinhole":
        und = cv2.undistortPoints(
            pts.reshape(-1, 1, 2), cam.K, cam.dist_array, None, None, None,
            (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 60, 1e-12),
        ).reshape(-1, 2)
        rays = np.concatenate([und, np.ones((len(und), 1))], axis=1)
        # undistortion of far corners can fold back for strong barrel distortion: check by reprojection
        back = project_points(cam, rays)
        ok = np.all(np.abs(back - pts) < 0.05, axis=1)
    else:
        xd = (pts[:, 0] - cam.cx_px) / cam.fx_px
        yd = (pts[:, 1] - cam.cy_px) / cam.fy_px
        rd = np.hypot(xd, yd)
        theta = _fisheye_theta(rd, cam.dist_array)
        with np.errstate(invalid="ignore", divide="ignore"):
            s = np.where(rd > 1e-12, np.sin(theta) / np.maximum(rd, 1e-12), 1.0)
        rays = np.stack([xd * s, yd * s, np.cos(theta)], axis=1)
        ok = np.isfinite(theta) & (theta <= np.radians(cam.sensor.max_fov_deg) / 2.0)
    return rays.reshape(*shape, 3), ok.reshape(shape)


def _fisheye_theta(rd: np.ndarray, k: np.ndarray) -> np.ndarray:
    """Invert theta_d = theta (1 + k1 th^2 + k2 th^4 + k3 th^6 + k4 th^8) by Newton's method."""
    th = rd.copy()
    for _ in range(30):
        t2 = th * th
        f = th * (1 + t2 * (k[0] + t2 * (k[1] + t2 * (k[2] + t2 * k[3])))) - rd
        df = 1 + t2 * (3 * k[0] + t2 * (5 * k[1] + t2 * (7 * k[2] + t2 * 9 * k[3])))
        th = th - f / np.where(np.abs(df) > 1e-9, df, 1e-9)
    bad = np.abs(th * (1 + th**2 * (k[0] + th**2 * (k[1] + th**2 * (k[2] + th**2 * k[3])))) - rd) > 1e-6
    return np.where(bad | (th < 0), np.nan, th)


def project_points(cam: CameraConfig, p_c: np.ndarray) -> np.ndarray:
    """Points (N, 3) in C -> pixels (N, 2). Points behind a pinhole camera give NaN."""
    p = np.asarray(p_c, dtype=np.float64).reshape(-1, 3)
    if cam.model == "pinhole":
        out = np.full((len(p), 2), np.nan)
        front = p[:, 2] > 1e-9
        if np.any(front):
            x = p[front, 0] / p[front, 2]  # (4.3)
            y = p[front, 1] / p[front, 2]  # (4.4)
            d = cam.dist_array
            k1, k2, p1, p2, k3 = d[:5]
            r2 = x * x + y * y  # (4.5)
            radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
            if len(d) >= 8:
                radial = radial / (1 + r2 * (d[5] + r2 * (d[6] + r2 * d[7])))
            xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)  # (4.6)
            yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y  # (4.7)
            out[front, 0] = cam.fx_px * xd + cam.cx_px  # (4.8)
            out[front, 1] = cam.fy_px * yd + cam.cy_px  # (4.9)
        return out
    k = cam.dist_array
    r = np.hypot(p[:, 0], p[:, 1])
    th = np.arctan2(r, p[:, 2])
    t2 = th * th
    thd = th * (1 + t2 * (k[0] + t2 * (k[1] + t2 * (k[2] + t2 * k[3]))))
    s = np.where(r > 1e-12, thd / np.maximum(r, 1e-12), 1.0 / np.maximum(p[:, 2], 1e-12))
    return np.stack([cam.fx_px * p[:, 0] * s + cam.cx_px, cam.fy_px * p[:, 1] * s + cam.cy_px], axis=1)
