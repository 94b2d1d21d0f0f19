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

from .config import CompanionConfig


def make_tracker(cfg: CompanionConfig) -> Any:
    import vision

    cal = cfg.camera.calibration
    p = Path(cal)
    if p.suffix in (".yaml", ".yml") and p.exists() and not _is_camera_config(p):
        from vision.calibration import load_calibration
        from vision.camera_model import THESIS_EXTRINSIC

        model, extr = load_calibration(p), THESIS_EXTRINSIC
    else:
        model, extr = vision.load_camera(cal)
    layout = vision.load_pad_layout(cfg.camera.pad)
    return vision.PadTracker(model, layout, None, extr.R_q_c, extr.p_q_c_m)


def _is_camera_config(p: Path) -> bool:
    try:
        import yaml

        data = yaml.safe_load(p.read_text())
    except Exception:  # noqa: BLE001
        return False
    return isinstance(data, dict) and "fx" in data or "model" in data and "width" in data


def open_source(cfg: CompanionConfig, to_local: Callable[[float], float | None]) -> Any:
    from vision import sources  # type: ignore[attr-defined]

    return sources.open_source(cfg.camera.source, to_local=to_local, fixed_delay_s=cfg.camera.fixed_delay_s,
                               connect_timeout_s=cfg.camera.connect_timeout_s)


def camera_factory(cfg: CompanionConfig, to_local: Callable[[float], float | None]) -> tuple[Callable[[], Any], Callable[[], Any]]:
    tracker = make_tracker(cfg)  # built now: a bad calibration / pad file is a start-up error
    return (lambda: open_source(cfg, to_local)), (lambda: tracker)
