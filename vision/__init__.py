"""Sans-IO vision: camera models, AprilTag detection, windowing, pad pose, attitude compensation.

(Camera *sources* that do IO live in :mod:`vision.sources`, imported on demand.)
"""

from .camera_model import CameraModel, Extrinsic, load_camera
from .compensation import compensate, predicted_in_camera
from .detector import BlankImage, DetectorConfig, TagDetection, TagDetector
from .pad_layout import PadLayout, TagSpec, load_pad_layout
from .pose import CameraPadPose, solve_pad_pose
from .tracker import Frame, PadTracker, TrackerConfig, TrackerStats
from .window import WindowConfig, compute_window

__all__ = [
    "BlankImage",
    "CameraModel",
    "CameraPadPose",
    "DetectorConfig",
    "Extrinsic",
    "Frame",
    "PadLayout",
    "PadTracker",
    "TagDetection",
    "TagDetector",
    "TagSpec",
    "TrackerConfig",
    "TrackerStats",
    "WindowConfig",
    "compensate",
    "compute_window",
    "load_camera",
    "load_pad_layout",
    "predicted_in_camera",
    "solve_pad_pose",
]
