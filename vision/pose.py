"""Pad pose T_M^C from all visible tags of a pad layout, solved together (thesis 2.26's T_M^C).

All corners are undistorted to normalized image coordinates first, so one
solver serves the pinhole and the fisheye model.  One tag: IPPE_SQUARE in the
tag frame; several: IPPE on the coplanar pad points; then Levenberg-Marquardt
on every corner.  IPPE's two-fold ambiguity (a small tag seen nearly
face-on) is broken by reprojection error, and when the errors are close by
the expected deck normal (the pad is near level; the caller knows "up" in C
from the attitude).

Covariance: first-order, cov = (J^T W J)^-1 with J the Jacobian of the
normalized projections w.r.t. (rvec, tvec) and W from a per-corner pixel
noise mapped through the local image scale.  It grows with range (about
Z^2 in depth, Z in the plane) and shrinks with the number of corners; it is
inflated when the fit residual exceeds the assumed noise.
"""

from __future__ import annotations

import dataclasses
import functools
import itertools
import math
from dataclasses import dataclass

import cv2
import numpy as np

from .camera_model import CameraModel
from .detector import TagDetection
from .pad_layout import PadLayout, R_m_t, TagSpec, tag_corners_m, tag_corners_t

_I3 = np.eye(3)
# ways of choosing one sighting per duplicated id tried before a frame is given up as ambiguous
_MAX_ID_CHOICES = 16
_MAX_NORMALIZED_R = 8.0  # ~83 deg off-axis: beyond it normalized coordinates are too ill-conditioned


@dataclass(frozen=True, eq=False)
class CameraPadPose:
    """Pad pose in the camera frame: p_c = R_c_m p_m + t_c_m_m."""

    R_c_m: np.ndarray  # (3, 3)
    t_c_m_m: np.ndarray  # (3,) pad origin in C
    cov_c_m2: np.ndarray  # (3, 3) covariance of t_c_m_m
    tag_ids: tuple[int, ...]
    reproj_rms_px: float
    corners_px: np.ndarray  # (4 n, 2) the corners used
    # layout-id detections left out of this fit: a second sighting of an id (an impostor printed with
    # our id) that the other tags disagree with, or a tag whose corners spoiled the joint fit
    rejected_tags: int = 0

    @property
    def n_tags(self) -> int:
        return len(self.tag_ids)


def solve_pad_pose(
    camera: CameraModel,
    layout: PadLayout,
    detections: list[TagDetection],
    *,
    sigma_px: float = 0.3,
    up_c: np.ndarray | None = None,
    ambiguity_ratio: float = 2.0,
) -> CameraPadPose | None:
    """Pose of the pad from its detected tags, or None if no usable tag.

    A layout id detected twice in one frame (something printed with our ids: another pad, a poster)
    has at most one real sighting.  Every way of taking one sighting per id is fitted; the one whose
    tags agree (reprojection RMS within ``max(1 px, 4 sigma)``) is kept, the other sightings are
    rejected (``rejected_tags``).  When no way agrees, or more than one does (a perfect copy, or a
    single id seen twice with nothing else to ask), the frame gives no pose rather than a guess.
    """
    by_id: dict[int, list[TagDetection]] = {}
    for d in detections:
        if layout.tag(d.tag_id) is None:
            continue  # not ours (other pads, false decodes of foreign ids)
        by_id.setdefault(d.tag_id, []).append(d)
    if not by_id:
        return None
    best = {i: ds[0] for i, ds in by_id.items() if len(ds) == 1}
    rejected = 0
    twice = sorted((i, ds) for i, ds in by_id.items() if len(ds) > 1)
    if twice:
        if math.prod(len(ds) for _, ds in twice) > _MAX_ID_CHOICES:
            return None  # a sheet of copies: nothing here can say which is the pad
        limit = max(1.0, 4.0 * sigma_px)
        agree: list[tuple[float, dict[int, TagDetection]]] = []
        for pick in itertools.product(*[[(i, d) for d in ds] for i, ds in twice]):
            trial = {**best, **dict(pick)}
            fit = _solve(camera, layout, trial, tuple(sorted(trial)), sigma_px, up_c, ambiguity_ratio)
            if fit is not None and fit.reproj_rms_px <= limit:
                agree.append((fit.reproj_rms_px, trial))
        if len(agree) != 1:
            return None
        best = agree[0][1]
        rejected = sum(len(ds) - 1 for _, ds in twice)
    pose = _solve(camera, layout, best, tuple(sorted(best)), sigma_px, up_c, ambiguity_ratio)
    # one bad tag (cut by an edge, blurred, mis-refined) spoils the joint fit: drop the worst one
    while pose is not None and pose.n_tags >= 2 and pose.reproj_rms_px > max(1.0, 4.0 * sigma_px):
        worst = max(pose.tag_ids, key=lambda i: _tag_residual(camera, layout.tag(i), best[i], pose))  # type: ignore[arg-type]
        keep = tuple(i for i in pose.tag_ids if i != worst)
        rejected += 1
        pose = _solve(camera, layout, best, keep, sigma_px, up_c, ambiguity_ratio)
    if pose is not None and rejected:
        pose = dataclasses.replace(pose, rejected_tags=rejected)
    return pose


def _tag_residual(camera: CameraModel, tag, det: TagDetection, pose: "CameraPadPose") -> float:
    proj = camera.project(tag_corners_m(tag) @ pose.R_c_m.T + pose.t_c_m_m)
    return float(np.nanmax(np.linalg.norm(proj - det.corners_px, axis=1)))


def _solve(camera: CameraModel, layout: PadLayout, best: dict[int, TagDetection], ids: tuple[int, ...],
           sigma_px: float, up_c: np.ndarray | None, ambiguity_ratio: float) -> "CameraPadPose | None":
    obj = _object_points(layout, ids)
    px = np.concatenate([best[i].corners_px for i in ids])
    norm = camera.undistort_points(px)
    # ndarray methods, not np.all / np.any: the same reductions without numpy's dispatch layer (issue 13:
    # the solve is ~20 small array operations per frame and their Python overhead was half its cost)
    if not np.isfinite(norm).all() or (np.hypot(norm[:, 0], norm[:, 1]) > _MAX_NORMALIZED_R).any():
        return None
    cands = _candidates(layout, ids, obj, norm)
    if not cands:
        return None
    scored = sorted(cands, key=lambda c: c[0])
    err, R, t = scored[0]
    slack = 0.5 / camera.fx_px  # half a pixel, in normalized units
    if up_c is not None and len(scored) > 1 and scored[1][0] < ambiguity_ratio * err + slack:
        up = np.asarray(up_c, float)
        # near-equal fits: the one whose deck normal is closer to "up" is the real one
        err, R, t = max(scored[:2], key=lambda c: float(c[1][:, 2] @ up))  # type: ignore[assignment]
    rvec, _ = cv2.Rodrigues(R)
    rvec, tvec = cv2.solvePnPRefineLM(obj, norm.reshape(-1, 1, 2), _I3, None, rvec, t.reshape(3, 1).copy())
    R = cv2.Rodrigues(rvec)[0]
    t = tvec.reshape(3)
    if t[2] <= 0 or not np.isfinite(t).all():
        return None
    if camera.model == "pinhole":
        # one call gives both the reprojection (for the residual) and the pixel-space Jacobian
        proj, J = cv2.projectPoints(obj, rvec, tvec, camera.K, camera.D)
        rms = _rms(proj.reshape(-1, 2) - px)
        cov = _cov_from_jacobian(J[:, :6] / sigma_px, sigma_px, rms)
    else:
        rms = _reproj_rms(camera, obj, px, R, t)
        cov = _covariance(camera, obj, norm, rvec, tvec, sigma_px, rms)
    return CameraPadPose(R_c_m=R, t_c_m_m=t, cov_c_m2=cov, tag_ids=ids, reproj_rms_px=rms, corners_px=px)


def _candidates(layout: PadLayout, ids: tuple[int, ...], obj: np.ndarray, norm: np.ndarray) -> list[tuple[float, np.ndarray, np.ndarray]]:
    """IPPE solutions as (rms reprojection error in normalized units, R_c_m, t_c_m)."""
    out: list[tuple[float, np.ndarray, np.ndarray]] = []
    try:
        if len(ids) == 1:
            tag = layout.tag(ids[0])
            assert tag is not None
            corners_t, Rmt, o = _single_tag_frame(tag)
            n, rvecs, tvecs, errs = cv2.solvePnPGeneric(
                corners_t, norm.reshape(-1, 1, 2), _I3, None, flags=cv2.SOLVEPNP_IPPE_SQUARE
            )
            for rv, tv, e in zip(rvecs, tvecs, np.ravel(errs)):
                R_c_t = cv2.Rodrigues(rv)[0]
                R_c_m = R_c_t @ Rmt.T
                out.append((float(e), R_c_m, tv.reshape(3) - R_c_m @ o))
        else:
            n, rvecs, tvecs, errs = cv2.solvePnPGeneric(obj, norm.reshape(-1, 1, 2), _I3, None, flags=cv2.SOLVEPNP_IPPE)
            out = [(float(e), cv2.Rodrigues(rv)[0], tv.reshape(3)) for rv, tv, e in zip(rvecs, tvecs, np.ravel(errs))]
    except cv2.error:
        return []
    return [(e, R, t) for e, R, t in out if np.isfinite(t).all() and t[2] > 0 and math.isfinite(e)]


def _reproj_rms(camera: CameraModel, obj: np.ndarray, px: np.ndarray, R: np.ndarray, t: np.ndarray) -> float:
    proj = camera.project(obj @ R.T + t)
    e = proj - px
    if not np.isfinite(e).all():
        return float("inf")
    return _rms(e)


def _rms(e: np.ndarray) -> float:
    """RMS length of the rows of ``e`` (N, 2): ``sqrt(mean(sum(e * e, axis=1)))`` bit for bit (np.mean is
    add.reduce over the rows divided by N, sqrt is correctly rounded either way) without np.mean's wrappers."""
    return math.sqrt(float((e * e).sum(axis=1).sum()) / e.shape[0])


@functools.lru_cache(maxsize=64)
def _object_points(layout: PadLayout, ids: tuple[int, ...]) -> np.ndarray:
    """The fitted tags' corners in M, stacked in ``ids`` order (4 n, 3); built once per tag set, read-only."""
    obj = np.concatenate([tag_corners_m(layout.tag(i)) for i in ids])  # type: ignore[arg-type]
    obj.setflags(write=False)
    return obj


@functools.lru_cache(maxsize=64)
def _single_tag_frame(tag: TagSpec) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One tag's IPPE_SQUARE corners in T, R_M^T and its centre in M (read-only, built once per tag)."""
    out = (tag_corners_t(tag.size_m), R_m_t(tag), np.array([tag.x_m, tag.y_m, 0.0]))
    for a in out:
        a.setflags(write=False)
    return out


def _covariance(camera: CameraModel, obj: np.ndarray, norm: np.ndarray, rvec: np.ndarray, tvec: np.ndarray,
                sigma_px: float, rms_px: float) -> np.ndarray:
    """Fisheye: normalized-plane Jacobian, per-corner noise = pixel noise over the local image scale."""
    _, J = cv2.projectPoints(obj, rvec, tvec, _I3, None)
    scale = camera.pixels_per_normalized_unit_many(norm)
    sig_n = sigma_px / np.repeat(scale, 2)
    return _cov_from_jacobian(J[:, :6] / sig_n[:, None], sigma_px, rms_px)


def _cov_from_jacobian(Jw: np.ndarray, sigma_px: float, rms_px: float) -> np.ndarray:
    """cov(t) from the noise-whitened Jacobian w.r.t. (rvec, tvec), inflated by the residual."""
    try:
        cov6 = np.linalg.inv(Jw.T @ Jw)
    except np.linalg.LinAlgError:
        cov6 = np.linalg.pinv(Jw.T @ Jw)
    inflate = max(1.0, (rms_px / sigma_px) ** 2) if sigma_px > 0 else 1.0
    cov = 0.5 * (cov6[3:, 3:] + cov6[3:, 3:].T) * inflate
    return cov
