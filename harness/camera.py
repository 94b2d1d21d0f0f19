"""Camera frames for the lockstep harness: rendered + PadTracker, or synthetic from truth (thesis 2.27).

The harness's one camera: at each capture instant it records what the camera
would see (an image from the sitl renderer, or the thesis simulation's
truth snapshot), and when that frame is delivered it turns it into the
PadObservation / FrameMiss the Lander consumes.  Ground truth enters only
through the renderer / the synthetic measurement model here.

Simulator shortcut (rendered mode, on unless ``render_padless_frames=True``):
a frame for which the renderer's own geometry says no pad pixel would be drawn
(``CameraSim.pad_in_frame``: pad outside the view or behind the camera, a
vision dropout) is neither rendered nor searched.  The renderer still draws
that frame's random numbers (``CameraSim.skip``), so every rendered frame is
bit-identical to a full render, and the tracker gets a ``vision.BlankImage``:
it plans its window / search exactly as for a real image and the detector
returns no tag, the same FrameMiss and tracker state as a padless image
(the ground texture gave 0 false detections in 1000 padless frames,
``scripts/bench_vision.py``).  In the thesis scenario that is the ~20 s of
approach before the pad enters the view: 45 % of the frames.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from estimation.measurements import FrameMiss, PadObservation
from guidance.lander import Lander
from sitl.scenario import Scenario
from sitl.world import World


#: Ground textures the harness's landings draw from (CameraSim ``ground_variants``).
GROUND_VARIANTS = 8

#: OpenCV worker threads for a process flying rendered landings (HarnessCamera ``opencv_threads``).
OPENCV_THREADS = 1


class HarnessCamera:
    """Camera frames -> PadObservation / FrameMiss, rendered+PadTracker or synthetic (2.27)."""

    def __init__(
        self, mode: str, scenario: Scenario, world: World, rng: np.random.Generator, *,
        render_padless_frames: bool = False, opencv_threads: int | None = OPENCV_THREADS,
    ) -> None:
        """``render_padless_frames``: render and search frames that provably show no pad too (slower,
        same results; see the module docstring).

        ``opencv_threads`` (rendered mode; None = leave OpenCV as it is): the lockstep loop is one
        thread by design and a campaign runs one landing per core, so OpenCV's worker pool (render,
        pre-blur) only competes with the other landings and its waiting costs CPU: measured with
        ``scripts/bench_landing.py --vision rendered --seeds 1-3`` on the 2-core machine under load,
        camera capture + process 6.6 -> 5.4 CPU s.  Process-wide (``cv2.setNumThreads``); images and
        detections do not depend on it (OpenCV splits rows between threads, it never reduces)."""
        from sitl.camera import load_camera_config, load_pad_config

        self.mode = mode
        self.render_padless_frames = render_padless_frames
        self.world = world
        self.rng = rng
        self.cam = load_camera_config(scenario.camera)
        self.pad = load_pad_config(scenario.pad)
        # The world renders through the camera as really mounted (scenario camera_mount_error_deg);
        # the tracker and the synthetic measurement's reconstruction keep the configured extrinsic.
        from sitl.camera.geometry import mounted_R_q_c

        self.R_q_c_cfg = Rotation.from_matrix(self.cam.R_q_c_matrix)
        self.R_q_c = mounted_R_q_c(self.R_q_c_cfg, scenario.camera_mount_error_deg)
        # synthetic mode: a body-frame vector seen by the true camera, read back through the configured one
        self._R_mount_q: Rotation | None = (None if self.R_q_c is self.R_q_c_cfg
                                            else self.R_q_c_cfg * self.R_q_c.inv())
        self.p_q_c = np.asarray(self.cam.t_q_c_m, dtype=float)
        self.dropouts = tuple(scenario.vision_dropouts)
        self.noise_m = 0.03  # thesis 4.3.1: 3 cm
        self.frame_id = 0
        # Capture-stamp error (scenario camera_stamp_offset_s / _jitter_s): what a wrongly configured
        # camera delay does to the stamps.  Its own stream, drawn only when the jitter is on, so every
        # other stream (and a landing without a stamp error) is unchanged.
        self.stamp_offset_s = float(scenario.camera_stamp_offset_s)
        self.stamp_jitter_s = float(scenario.camera_stamp_jitter_s)
        self._stamp_rng = world.rng("camera_stamp")
        # Tag corners in M (4 per tag) for the thesis sim's rule "the four corners of the target in view",
        # applied per tag: a multi-tag pad is seen when any one of its tags is whole in the image.
        pts = []
        for tg in self.pad.tags:
            h = tg.size_m / 2
            c, s = math.cos(math.radians(tg.yaw_deg)), math.sin(math.radians(tg.yaw_deg))
            for dx, dy in ((-h, -h), (h, -h), (h, h), (-h, h)):
                pts.append([tg.x_m + c * dx - s * dy, tg.y_m + s * dx + c * dy, 0.0])
        self.corners_m = np.array(pts)
        if mode == "rendered":
            from sitl.camera import CameraSim
            import vision

            if opencv_threads is not None:
                import cv2

                cv2.setNumThreads(int(opencv_threads))

            # Eight landing sites' ground textures, built once per process (see CameraSim): the
            # campaign's clutter still varies, and the per-landing set-up cost goes away.
            self.sim = CameraSim(self.cam, self.pad, world.rng("harness_render"), vision_dropouts=self.dropouts,
                                 ground_variants=GROUND_VARIANTS)
            cam_model, extr = vision.load_camera(scenario.camera)
            layout = vision.load_pad_layout(scenario.pad)
            self.tracker = vision.PadTracker(cam_model, layout, None, extr.R_q_c, extr.p_q_c_m)

    @property
    def frames_skipped(self) -> int:
        """Frames captured but neither rendered nor searched (the renderer counts them)."""
        return self.sim.frames_skipped if self.mode == "rendered" else 0

    def in_dropout(self, t: float) -> bool:
        return any(t0 <= t < t0 + d for t0, d in self.dropouts)

    def stamp(self, t_cap: float) -> float:
        """The capture time the frame is stamped with: exact unless the scenario sets a stamp error."""
        t = t_cap + self.stamp_offset_s
        if self.stamp_jitter_s > 0.0:
            t += self.stamp_jitter_s * float(self._stamp_rng.standard_normal())
        return t

    def capture(self, t_cap: float) -> Any:
        """Everything the camera records at t_cap (an image, or the synthetic truth snapshot), stamped
        with :meth:`stamp` (the Lander and the tracker only ever see the stamp)."""
        self.frame_id += 1
        t_stamp = self.stamp(t_cap)
        R_e_c, p_e_c = self.world.camera_pose(self.R_q_c, self.p_q_c, t_cap)
        R_e_m, p_e_m = self.world.pad_pose(t_cap)
        if self.mode == "rendered":
            if self.render_padless_frames:
                img = self.sim.render(R_e_c, p_e_c, R_e_m, p_e_m, t_s=t_cap)
            else:
                img = self.sim.render_if_pad(R_e_c, p_e_c, R_e_m, p_e_m, t_s=t_cap)
                if img is None:  # the renderer proved the frame padless and skipped it (module docstring)
                    import vision

                    img = vision.BlankImage(self.sim.shape)
            return ("img", self.frame_id, t_stamp, img)
        R_e_q, p_cg = self.world.vehicle_pose(t_cap)
        visible = not self.in_dropout(t_cap) and self._pad_in_view(R_e_c, p_e_c, R_e_m, p_e_m)
        return ("syn", self.frame_id, t_stamp, (visible, R_e_q, p_cg, R_e_m, p_e_m, t_cap))

    def _tilt_at_stamp(self, t_stamp: float) -> Rotation:
        """The TRUE tilt (R_Q^Q0) at the stamp instant, from the world's pose history; a stamp ahead of
        the world's clock is extrapolated at the current body rate."""
        t_now = self.world.t_s
        R, _ = self.world.vehicle_pose(min(t_stamp, t_now))
        if t_stamp > t_now:
            w = np.asarray(self.world.truth().omega_q_radps, dtype=float)
            R = R * Rotation.from_rotvec((t_stamp - t_now) * w)
        return Rotation.from_euler("z", -R.as_euler("ZYX")[0]) * R

    def _pad_in_view(self, R_e_c: Rotation, p_e_c: np.ndarray, R_e_m: Rotation, p_e_m: np.ndarray) -> bool:
        from sitl.camera import project_points

        pts_e = R_e_m.apply(self.corners_m) + p_e_m
        pts_c = R_e_c.inv().apply(pts_e - p_e_c)
        front = pts_c[:, 2] > 0.05
        uv = np.full((len(pts_c), 2), np.nan)
        if np.any(front):
            uv[front] = project_points(self.cam, pts_c[front])
        inside = (np.isfinite(uv).all(axis=1) & (uv[:, 0] >= 0) & (uv[:, 0] <= self.cam.width_px - 1)
                  & (uv[:, 1] >= 0) & (uv[:, 1] <= self.cam.height_px - 1))
        return bool(np.any(inside.reshape(-1, 4).all(axis=1)))

    def process(self, item: Any, lander: Lander) -> PadObservation | FrameMiss:
        kind, fid, t_cap, data = item
        R_est = lander.attitude_at(t_cap)
        if kind == "img":
            import vision

            frame = vision.Frame(fid, t_cap, data)
            return self.tracker.process(frame, R_est, lander.predict_p_rel_q0(t_cap))
        visible, R_e_q, p_cg, R_e_m, p_e_m, t_true = data
        if not visible or R_est is None:
            return FrameMiss(t_cap, fid)
        # The thesis simulation's measurement (4.3.1, 2.27): the TRUE relative position in the body-planar
        # frame Q0 (the vehicle's actual heading) plus 3 cm Gaussian noise, when the whole pad is in view.
        # (Rendered frames instead go through the real chain, with the autopilot's attitude error.)
        yaw = R_e_q.as_euler("ZYX")[0]
        R_q0_e = Rotation.from_euler("z", -yaw)
        p_r = R_q0_e.apply(p_e_m - p_cg)
        if t_cap != t_true:
            # A stamp error: the real chain measures in the body frame and de-rotates with the attitude
            # at the stamp, so the measurement turns by the tilt the vehicle made between exposure and stamp.
            R_tilt_true = R_q0_e * R_e_q
            p_r = (self._tilt_at_stamp(t_cap) * R_tilt_true.inv()).apply(p_r)
        if self._R_mount_q is not None:
            # the real chain measures in the TRUE camera frame and turns it into Q with the configured
            # extrinsic: p_q_meas = R_q_c_cfg R_q_c_true^T p_q (the CG-camera offset is small: ignored)
            R_tilt_true = R_q0_e * R_e_q
            p_r = (R_tilt_true * self._R_mount_q * R_tilt_true.inv()).apply(p_r)
        p_r = p_r + self.rng.normal(0.0, self.noise_m, 3)
        R_q0_m = R_q0_e * R_e_m
        return PadObservation(t_cap, p_r, np.eye(3) * self.noise_m**2, R_q0_m, len(self.pad.tags), fid)


def vision_available() -> bool:
    """True when vision.PadTracker exists (rendered frames can be processed)."""
    try:
        import vision

        return hasattr(vision, "PadTracker") and hasattr(vision, "Frame")
    except Exception:  # noqa: BLE001 - any import problem means "not available"
        return False
