"""Builds the camera source and the pad tracker the daemon's camera worker runs.

The tracker is ``vision.PadTracker`` on the configured camera calibration
(``config/cameras`` name or an OpenCV / ROS calibration file) and pad layout.
Sources come from :mod:`vision.sources` (sitl socket, V4L2, GStreamer, file):
frames must be stamped on the companion clock, so the sitl source (whose
protocol carries capture time in autopilot boot microseconds) is handed the
daemon's TIMESYNC map.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable

from config.loader import ConfigError

from .config import CompanionConfig, parse_sitl_source


def load_camera_model(cfg: CompanionConfig) -> tuple[Any, Any]:
    """(CameraModel, Extrinsic) from a config/cameras name/path, or an OpenCV / ROS calibration file."""
    import numpy as np
    from scipy.spatial.transform import Rotation

    import vision
    from vision.camera_model import Extrinsic

    cam = cfg.camera
    p = Path(cam.calibration)
    if p.exists() and not _is_camera_config(p):
        from vision.calibration import load_calibration

        # Raised with no source: the caller (companion.preflight) names the companion config.
        if cam.R_q_c_rows is None or cam.p_q_c_m is None:
            missing = " and ".join(k for k, v in (("camera.R_q_c_rows", cam.R_q_c_rows), ("camera.p_q_c_m", cam.p_q_c_m))
                                   if v is None)
            raise ConfigError(
                "", missing,
                f"missing: camera.calibration {p} is a bare OpenCV / ROS calibration, which carries no camera mount; "
                "set camera.R_q_c_rows (9 values) and camera.p_q_c_m (3 values, m): T_C^Q, thesis (4.12)",
            )
        M = np.array(cam.R_q_c_rows, dtype=float).reshape(3, 3)
        if not np.allclose(M @ M.T, np.eye(3), atol=1e-6) or np.linalg.det(M) < 0.999:
            raise ConfigError("", "camera.R_q_c_rows", "expected a rotation matrix (orthonormal, det +1), row by row")
        return load_calibration(p), Extrinsic(R_q_c=Rotation.from_matrix(M), p_q_c_m=np.array(cam.p_q_c_m, dtype=float))
    return vision.load_camera(cam.calibration)


def load_pad(cfg: CompanionConfig) -> Any:
    import vision

    return vision.load_pad_layout(cfg.camera.pad)


def make_tracker(cfg: CompanionConfig) -> Any:
    import vision

    model, extr = load_camera_model(cfg)
    return vision.PadTracker(model, load_pad(cfg), None, extr.R_q_c, extr.p_q_c_m)


def _is_camera_config(p: Path) -> bool:
    """A config/cameras-style file (own intrinsics keys and mount) rather than an OpenCV / ROS calibration."""
    from config.loader import load_yaml

    try:
        data = load_yaml(p)
    except ConfigError:  # OpenCV's %YAML:1.0 is not YAML PyYAML reads; load_calibration words the rest
        return False
    return "fx_px" in data or "width_px" in data


def open_source(cfg: CompanionConfig, to_local: Callable[[float], float | None], size: tuple[int, int] | None) -> Any:
    """``sitl://HOST:PORT`` -> the sitl socket (capture times mapped through TIMESYNC); else VideoCapture."""
    from vision.sources import SitlSocketSource, VideoCaptureSource

    src = cfg.camera.source.strip()
    if src.startswith("sitl://"):
        host, port = parse_sitl_source(src)  # validated with the config already

        def boot_us_to_local(t_us: int) -> float | None:
            t = to_local(t_us * 1e-6)
            return None if t is None else t - cfg.camera.fixed_delay_s

        return SitlSocketSource(host, port, boot_us_to_local, expected_size=size,
                                connect_timeout_s=cfg.camera.connect_timeout_s)
    return VideoCaptureSource(int(src) if src.isdigit() else src, fixed_delay_s=cfg.camera.fixed_delay_s, expected_size=size)


def camera_factory(cfg: CompanionConfig, to_local: Callable[[float], float | None],
                   tracker: Any = None) -> tuple[Callable[[], Any], Callable[[], Any]]:
    """(open_source, make_tracker); ``tracker`` is the one :mod:`companion.preflight` built, else built now."""
    if tracker is None:
        tracker = make_tracker(cfg)  # built now: a bad calibration / pad file is a start-up error
    size = (tracker.camera.width_px, tracker.camera.height_px)
    return (lambda: open_source(cfg, to_local, size)), (lambda: tracker)
