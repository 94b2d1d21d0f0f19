"""The rendered camera and the real tracker side by side, for measurements (benchmarks, pad visibility).

One :class:`VisionRig` holds what ``scripts/bench_vision.py`` and ``scripts/pad_visibility.py``
both need for a camera file and a pad file: the sitl renderer (``CameraSim``, thesis 4.3.1), the
vision side's camera model, extrinsic T_C^Q (4.12) and pad layout, and PadTrackers built on them.
:meth:`VisionRig.render_body` renders from a *vehicle* pose through the camera's extrinsic, so a
caller places the CG, not the camera (the lever arm matters low over the pad).

Ground truth enters only here and in the caller's scoring, never in the tracker: the tracker gets
the image, the attitude at capture and (optionally) a prediction, as on the vehicle.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from sitl.camera import CameraConfig, CameraMotion, CameraSim, load_camera_config
from sitl.camera.geometry import camera_pose
from vision import CameraModel, Extrinsic, PadLayout, PadTracker, TrackerConfig, load_camera, load_pad_layout


@dataclass(frozen=True, eq=False)
class VisionRig:
    """Renderer + vision models for one (camera, pad) pair; build with :meth:`build`."""

    cam_cfg: CameraConfig  # the renderer's view of the camera file
    sim: CameraSim
    camera: CameraModel  # the vision side's view of the same file
    ext: Extrinsic
    layout: PadLayout

    @staticmethod
    def build(camera: str, pad: str, rng: np.random.Generator, **sim_kw: object) -> "VisionRig":
        """``camera`` / ``pad``: names in ``config/cameras`` / ``config/pads`` (or paths); ``rng`` seeds
        the renderer (ground texture, noise bank, gain jitter); ``sim_kw`` go to ``CameraSim``."""
        cam_cfg = load_camera_config(camera)
        sim = CameraSim(cam_cfg, pad, rng, **sim_kw)  # type: ignore[arg-type]
        cam, ext = load_camera(camera)
        return VisionRig(cam_cfg, sim, cam, ext, load_pad_layout(pad))

    def tracker(self, cfg: TrackerConfig | None = None) -> PadTracker:
        """A fresh PadTracker with this camera's model and configured extrinsic."""
        return PadTracker(self.camera, self.layout, cfg, self.ext.R_q_c, self.ext.p_q_c_m)

    def camera_pose(self, R_e_q: Rotation, p_e_q_m: np.ndarray) -> tuple[Rotation, np.ndarray]:
        """T_C^E from the vehicle's pose and the extrinsic (4.12)."""
        return camera_pose(R_e_q, p_e_q_m, self.ext.R_q_c, self.ext.p_q_c_m)

    def render_body(
        self, R_e_q: Rotation, p_e_q_m: np.ndarray, R_e_m: Rotation, p_e_m: np.ndarray, *, t_s: float = 0.0,
        omega_q_radps: np.ndarray | None = None, v_e_mps: np.ndarray | None = None,
    ) -> np.ndarray:
        """The frame the camera takes with the vehicle (CG) at (R_e_q, p_e_q_m) and the pad at (R_e_m, p_e_m);
        body rates / velocity (if given) blur it over the exposure."""
        R_e_c, p_e_c = self.camera_pose(R_e_q, p_e_q_m)
        motion = None
        if omega_q_radps is not None or v_e_mps is not None:
            motion = CameraMotion.from_body(
                R_e_q, np.zeros(3) if omega_q_radps is None else omega_q_radps,
                np.zeros(3) if v_e_mps is None else v_e_mps, self.ext.R_q_c)
        return self.sim.render(R_e_c, p_e_c, R_e_m, p_e_m, t_s=t_s, motion=motion)


__all__ = ["VisionRig"]
