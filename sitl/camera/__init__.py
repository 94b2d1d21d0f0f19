"""The simulated downward camera: config loaders, renderer, frame server (issue 4).

No dependency on ``vision``: the lockstep harness renders in-process with
:class:`CameraSim`; the ``sitl`` program streams frames over the protocol in
``docs/camera-protocol.md`` (:mod:`sitl.camera.server`).
"""

from .config import CameraConfig, PadConfig, SensorConfig, TagConfig, load_camera_config, load_pad_config
from .render import CameraMotion, CameraSim
from .rays import project_points

__all__ = [
    "CameraConfig",
    "CameraMotion",
    "CameraSim",
    "PadConfig",
    "SensorConfig",
    "TagConfig",
    "load_camera_config",
    "load_pad_config",
    "project_points",
]
