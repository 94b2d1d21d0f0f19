"""PadTracker: one camera frame + the attitude at its capture instant -> PadObservation | FrameMiss.

Search vs track (4.2.2): with no prediction (or after ``window_max_misses``
windowed misses in a row) the whole frame is searched at
``search_decimate`` (2; 3 for 1280 px wide images, see ``search_width_px``); with a prediction of P_r the window around its
reprojection is processed at ``track_decimate`` (1), or, with
``track_decimate_auto``, at the coarsest decimation that still leaves the
largest tag expected inside the window ``auto_px_per_decimate`` pixels per
decimation step (a 300 px tag does not need full resolution).

The tracker is pure apart from counters and the miss streak: the caller
looks up ``R_e_q_at_capture`` in its attitude history (``AttitudeHistory.at``)
at ``frame.t_capture_s`` (4.13); it never uses "the latest" attitude.
Bad input (wrong type / size / dtype, no attitude) drops the frame: a
FrameMiss is returned and the reason counted in ``stats``; no exception
leaves :meth:`PadTracker.process`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from config.loader import param
from estimation.measurements import FrameMiss, PadObservation

from .camera_model import CameraModel
from .compensation import R_q0_q, compensate, matrix_to_quat_xyzw, predicted_in_camera
from .detector import BlankImage, DetectorConfig, TagDetection, TagDetector
from .pad_layout import PadLayout
from .pose import CameraPadPose, solve_pad_pose
from .window import Window, WindowConfig, compute_window

_DECIMATIONS = (1.0, 1.5, 2.0, 3.0, 4.0)


@dataclass(frozen=True, eq=False)
class Frame:
    """A camera frame stamped with its capture time on the companion clock (4.13)."""

    frame_id: int
    t_capture_s: float
    image: np.ndarray  # uint8 H x W; or a detector.BlankImage (a frame known to show no tag)


@dataclass(frozen=True)
class TrackerConfig:
    detector: DetectorConfig = field(default_factory=DetectorConfig)
    window: WindowConfig = field(default_factory=WindowConfig)
    corner_sigma_px: float = param(0.3, min=0.01, max=10.0, unit="px", doc="assumed corner noise for the covariance")
    attitude_sigma_rad: float = param(0.005, min=0.0, max=0.2, unit="rad", doc="attitude error folded into cov")
    min_cov_m: float = param(0.005, min=0.0, max=1.0, unit="m", doc="floor on each position std")
    window_max_misses: int = param(2, min=0, max=1000, doc="windowed misses in a row before a full search")
    search_on_window_miss: bool = True
    track_decimate_auto: bool = True
    auto_px_per_decimate: float = param(22.0, min=8.0, max=200.0, unit="px")
    track_prefilter_min_px: float = param(
        24.0, min=0.0, max=1000.0, unit="px",
        doc="pre-blur the window when the largest tag inside is at least this big after decimation")
    # a window not pre-blurred: blur its flat areas only (detector.flat_blur).  Off by default until a
    # campaign re-fly validates it: bench_vision's windowed p99 5.4 -> 3.6 ms with it, same detection
    # rates, corners within 0.15 px, but it moved a weaving-target landing (weave_mild seed 1) from
    # 0.009 to 0.155 m in a spot check (docs/latency.md)
    track_flat_prefilter: bool = False
    # (issue 13) a pad is a deck, roof or landing plate: near level.  A pose whose deck normal is
    # further than this from "up" (the attitude at capture) is something else printed with our ids
    # (a poster on a wall, a tilted board) or a wrong IPPE branch: rejected and counted, never fused.
    # 35 deg leaves a ship deck's roll (15-20 deg in a heavy sea) and the attitude error far inside.
    max_pad_tilt_deg: float = param(35.0, min=5.0, max=90.0, unit="deg",
                                    doc="reject a pad pose tilted more than this from level")
    track_flat_max_decimate: float = param(
        1.5, min=1.0, max=8.0,
        doc="flat-area blur only up to this decimation: coarser, the window is cheap anyway, and the "
            "filter would let tags of a few decimated pixels decode, whose corners spoil the joint fit")


@dataclass
class TrackerStats:
    frames: int = 0
    observations: int = 0
    misses: int = 0
    search_frames: int = 0
    track_frames: int = 0
    window_fallbacks: int = 0  # a prediction existed but the window was clamped away / behind
    dropped_bad_frame: int = 0
    dropped_no_attitude: int = 0
    dropped_bad_time: int = 0
    errors: int = 0
    # (issue 13) sightings of our tag ids that were not the pad: a pose tilted past max_pad_tilt_deg,
    # a frame whose duplicated ids the other tags could not tell apart, and single tags left out of a
    # fit (a duplicate the others disagreed with, a tag spoiling the joint fit)
    rejected_tilted: int = 0
    rejected_ambiguous: int = 0
    rejected_tags: int = 0

    @property
    def rejected(self) -> int:
        """Frames or tags rejected as not being the pad (the status line's ``rej``)."""
        return self.rejected_tilted + self.rejected_ambiguous + self.rejected_tags


class PadTracker:
    def __init__(
        self,
        camera_model: CameraModel,
        pad_layout: PadLayout,
        detector_cfg: DetectorConfig | TrackerConfig | None = None,
        R_q_c: Rotation | np.ndarray | None = None,
        p_q_c_m: np.ndarray | None = None,
    ) -> None:
        if isinstance(detector_cfg, TrackerConfig):
            cfg = detector_cfg
        else:
            cfg = TrackerConfig(detector=detector_cfg or DetectorConfig())
        self.cfg = cfg
        self.camera = camera_model
        self.layout = pad_layout
        if R_q_c is None:
            R_q_c = np.array([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])  # (4.12)
        self.R_q_c = R_q_c.as_matrix() if isinstance(R_q_c, Rotation) else np.asarray(R_q_c, float).reshape(3, 3)
        self.p_q_c_m = np.array([0.06, 0.0, -0.09]) if p_q_c_m is None else np.asarray(p_q_c_m, float).reshape(3)
        self.detector = TagDetector(cfg.detector)
        self._min_cov_m2 = (cfg.min_cov_m**2) * np.eye(3)  # the covariance floor added to every observation
        self.stats = TrackerStats()
        self._miss_streak = 0
        # diagnostics of the last processed frame (benchmarks, logs)
        self.last_pose: CameraPadPose | None = None
        self.last_window: Window | None = None
        self.last_mode: str = ""
        self.last_decimate: float = 0.0
        self.last_detections: list[TagDetection] = []

    @classmethod
    def from_names(cls, camera: str = "ueye752", pad: str = "default", cfg: TrackerConfig | None = None) -> "PadTracker":
        """Tracker for ``config/cameras/<camera>.yaml`` (intrinsics + extrinsic) and ``config/pads/<pad>.yaml``."""
        from .camera_model import load_camera
        from .pad_layout import load_pad_layout

        cam, ext = load_camera(camera)
        return cls(cam, load_pad_layout(pad), cfg, ext.R_q_c, ext.p_q_c_m)

    # -- camera-frame result (benchmarks) ----------------------------------------------------
    def detect_camera(
        self, image: np.ndarray, R_e_q: Rotation | np.ndarray | None = None, predicted_p_c_m: np.ndarray | None = None
    ) -> CameraPadPose | None:
        """Detection + pose in C only (no attitude compensation)."""
        win, dec, blur = None, self.cfg.detector.track_decimate, False
        planned_dec = 1.0
        if predicted_p_c_m is not None and self._miss_streak < max(1, self.cfg.window_max_misses):
            size, dec, blur = self._plan(predicted_p_c_m)
            planned_dec = dec
            win = compute_window(self.camera, predicted_p_c_m, self.cfg.window, size)
            if win is None:
                self.stats.window_fallbacks += 1
        up_c = None
        if R_e_q is not None:
            Rm = R_e_q.as_matrix() if isinstance(R_e_q, Rotation) else np.asarray(R_e_q, float)
            up_c = self.R_q_c.T @ Rm[2, :]  # E's z axis seen in C: (R_e_q R_q_c)^T e_z
        if win is not None:
            self.stats.track_frames += 1
            self.last_mode, self.last_window, self.last_decimate = "track", win, dec
            # no full blur (small tags): blur the flat areas only (the noise that makes it slow)
            dets = self.detector.detect(image, win.roi, dec, prefilter=blur,
                                        flat_prefilter=(not blur and self.cfg.track_flat_prefilter
                                                        and dec <= self.cfg.track_flat_max_decimate))
            pose = self._plausible(solve_pad_pose(self.camera, self.layout, dets, sigma_px=self.cfg.corner_sigma_px,
                                                  up_c=up_c), dets, up_c)
            if pose is not None or not self.cfg.search_on_window_miss:
                self.last_detections = dets
                self._count(pose)
                return pose
        self.stats.search_frames += 1
        dec = self.detector.search_decimation(self.camera.width_px)
        if predicted_p_c_m is not None and win is None and self._miss_streak < max(1, self.cfg.window_max_misses):
            # (4.2.2) whole frame because the window was clamped away; the prediction still says how big
            # the tags are, so no finer than needed (a 100 px tag near the edge does not need decimation 2)
            dec = max(dec, planned_dec)
        self.last_mode, self.last_window, self.last_decimate = "search", None, dec
        dets = self.detector.detect(image, None, dec, prefilter=dec > 1.0)
        self.last_detections = dets
        pose = self._plausible(solve_pad_pose(self.camera, self.layout, dets, sigma_px=self.cfg.corner_sigma_px,
                                              up_c=up_c), dets, up_c)
        self._count(pose)
        return pose

    def _plausible(self, pose: CameraPadPose | None, dets: list[TagDetection],
                   up_c: np.ndarray | None) -> CameraPadPose | None:
        """``pose`` if it can be the pad, else None; what was rejected is counted in ``stats``."""
        if pose is None:
            ids = [d.tag_id for d in dets if self.layout.tag(d.tag_id) is not None]
            if len(ids) != len(set(ids)):
                self.stats.rejected_ambiguous += 1  # our ids twice and nothing to choose by
            return None
        self.stats.rejected_tags += pose.rejected_tags
        if up_c is not None:
            # the deck normal (M's z, R_c_m[:, 2]) against "up" in C, both unit vectors
            cos_tilt = float(pose.R_c_m[:, 2] @ up_c)
            if cos_tilt < math.cos(math.radians(self.cfg.max_pad_tilt_deg)):
                self.stats.rejected_tilted += 1
                return None
        return pose

    def _count(self, pose: CameraPadPose | None) -> None:
        self.last_pose = pose
        self._miss_streak = 0 if pose is not None else self._miss_streak + 1

    def _plan(self, p_c: np.ndarray) -> tuple[tuple[float, float] | None, float, bool]:
        """Window size and decimation for a predicted pad centre ``p_c`` in C.

        Target: the largest useful tag (>= ``useful_tag_px``) that can still be wholly inside the
        largest window (more pixels = better pose); the window covers it plus ``n_sigma``
        prediction sigmas.  Decimation: the
        coarsest that leaves the largest tag wholly inside the window ``auto_px_per_decimate``
        pixels per decimation step.  Pre-blur when that tag stays big enough after decimation
        (noise on flat deck/ground is what makes the detector slow); else, with
        ``track_flat_prefilter``, the window's flat areas only are blurred (issue 13: those
        un-blurred windows of 14-24 px tags were the detector's p99, 3-5 ms for 0.9 ms blurred),
        which keeps the small tags and their corners as they are.
        """
        wc = self.cfg.window
        d = self.cfg.detector.track_decimate
        p = np.asarray(p_c, float)
        rng_m = float(np.linalg.norm(p))
        if p[2] <= 1e-3 or rng_m <= 1e-3:
            return None, d, False
        scale = self.camera.pixels_per_normalized_unit(p[0] / p[2], p[1] / p[2]) / rng_m  # px per metre
        sigma_px = (wc.sigma_m + wc.sigma_frac * rng_m) * scale
        reach = [((math.hypot(t.x_m, t.y_m) + 0.71 * t.size_m) * scale, t.size_m * scale) for t in self.layout.tags]
        fits = 0.5 * min(wc.width_px, wc.height_px, self.camera.width_px, self.camera.height_px)
        useful = [(px, r) for r, px in reach if px >= wc.useful_tag_px and r <= fits]
        size: tuple[float, float] | None = None
        if wc.adaptive and useful:
            half = max(useful)[1] + wc.n_sigma * sigma_px
            size = (2.0 * half, 2.0 * half)
        half_w = 0.5 * min(size[0] if size else wc.width_px, wc.width_px)
        half_h = 0.5 * min(size[1] if size else wc.height_px, wc.height_px)
        inside = [px for r, px in reach if r <= min(half_w, half_h)]
        best_px = max(inside, default=0.0)
        if self.cfg.track_decimate_auto:
            for cand in reversed(_DECIMATIONS):
                if cand >= d and best_px / cand >= self.cfg.auto_px_per_decimate:
                    d = cand
                    break
        blur = self.cfg.track_prefilter_min_px > 0 and best_px / d >= self.cfg.track_prefilter_min_px
        return size, d, blur

    # -- the landing core's measurement -----------------------------------------------------
    def process(
        self, frame: Frame, R_e_q_at_capture: Rotation | None, predicted_p_rel_q0_m: np.ndarray | None = None
    ) -> PadObservation | FrameMiss:
        """(2.26) measurement for one frame, or FrameMiss.  Never raises."""
        self.stats.frames += 1
        try:
            if not isinstance(frame, Frame):
                raise TypeError("not a Frame")
            t = float(frame.t_capture_s)
            fid = int(frame.frame_id)
        except (TypeError, ValueError):
            self.stats.dropped_bad_frame += 1
            return FrameMiss(t_capture_s=float("nan"), frame_id=0)
        miss = FrameMiss(t_capture_s=t, frame_id=fid)
        if not math.isfinite(t):
            self.stats.dropped_bad_time += 1
            return miss
        img = getattr(frame, "image", None)
        shape = (self.camera.height_px, self.camera.width_px)
        if isinstance(img, BlankImage):
            ok = tuple(img.shape) == shape  # a known-empty frame: the detector returns nothing for it
        else:
            ok = isinstance(img, np.ndarray) and img.dtype == np.uint8 and img.ndim == 2 and img.shape == shape
        if not ok:
            self.stats.dropped_bad_frame += 1
            return miss
        if R_e_q_at_capture is None:
            self.stats.dropped_no_attitude += 1
            return miss
        try:
            R_e_q = R_e_q_at_capture.as_matrix()  # once: the helpers below take matrices
            Rq0q = None  # R_q0_q(R_e_q), built once for the prediction and the compensation
            p_c = None
            if predicted_p_rel_q0_m is not None:
                pr = np.asarray(predicted_p_rel_q0_m, float).reshape(3)
                if np.isfinite(pr).all():
                    Rq0q = R_q0_q(R_e_q)
                    p_c = predicted_in_camera(R_e_q, self.R_q_c, self.p_q_c_m, pr, R_q0_q_m=Rq0q)  # (4.2)
            pose = self.detect_camera(img, R_e_q, p_c)
            if pose is None:
                self.stats.misses += 1
                return miss
            p_rel, R_q0_m, cov = compensate(
                R_e_q, self.R_q_c, self.p_q_c_m, pose.R_c_m, pose.t_c_m_m, pose.cov_c_m2,
                self.cfg.attitude_sigma_rad, R_q0_q_m=Rq0q,
            )
            cov = cov + self._min_cov_m2
            self.stats.observations += 1
            return PadObservation(
                t_capture_s=t, p_rel_q0_m=p_rel, cov_q0_m2=cov,
                R_q0_m=Rotation.from_quat(matrix_to_quat_xyzw(R_q0_m)), n_tags=pose.n_tags, frame_id=fid,
            )
        except Exception:  # noqa: BLE001 - contract: a frame never crashes the caller; counted
            self.stats.errors += 1
            return miss
