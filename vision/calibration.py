"""Camera calibration import: OpenCV YAML (cv2.FileStorage) and ROS camera_info YAML.

Both pinhole (plumb_bob / rational_polynomial: OpenCV radial-tangential,
(4.6)-(4.7)) and fisheye (ROS ``equidistant`` / OpenCV fisheye model).  Any
problem raises :class:`config.loader.ConfigError` naming the file, the key
and what was expected, never a bare cv2 / yaml exception.

OpenCV files have no standard model field: the model is taken from a
``distortion_model`` / ``camera_model`` / ``model`` string if present
(``fisheye`` / ``equidistant`` -> fisheye), else from the ``model``
argument, else pinhole when the count says so (5, 8 coefficients).  Four
coefficients are valid for both models, so without a model that is an
error, not a guess.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import yaml

from config.loader import ConfigError, parse_yaml

from .camera_model import CameraModel

_FISHEYE_NAMES = {"fisheye", "equidistant", "kannala_brandt", "kb4"}
_PINHOLE_NAMES = {"plumb_bob", "rational_polynomial", "pinhole", "radtan", "radial-tangential"}


def load_calibration(path: str | Path, model: str | None = None, name: str | None = None) -> CameraModel:
    """Read an OpenCV or ROS calibration file into a CameraModel."""
    p = Path(path)
    src = str(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(src, "", "calibration file not found") from None
    except (OSError, UnicodeDecodeError) as err:
        raise ConfigError(src, "", f"cannot read calibration file ({err})") from None
    if text.lstrip().startswith("%YAML") or "!!opencv-matrix" in text:
        return _load_opencv(p, src, model, name)
    try:
        data = parse_yaml(text, src)  # a key given twice is an error, not "the last wins"
    except yaml.YAMLError as err:
        raise ConfigError(src, "", f"not a calibration file: invalid YAML ({getattr(err, 'problem', err)})") from None
    if not isinstance(data, dict):
        raise ConfigError(src, "", "not a calibration file: expected a YAML mapping")
    return _load_ros(data, src, model, name)


def _model_from(value: object, src: str, key: str) -> str:
    v = str(value).strip().lower()
    if v in _FISHEYE_NAMES:
        return "fisheye"
    if v in _PINHOLE_NAMES:
        return "pinhole"
    raise ConfigError(src, key, f"unknown distortion model {value!r} (expected plumb_bob, rational_polynomial, equidistant or fisheye)")


def _build(src: str, name: str, model: str, w: object, h: object, K: np.ndarray, D: np.ndarray, key_k: str, key_d: str) -> CameraModel:
    for key, v in (("image_width", w), ("image_height", h)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or int(v) != v or int(v) <= 0:
            raise ConfigError(src, key, f"expected a positive integer, got {v!r}")
    if K.shape != (3, 3) or not np.all(np.isfinite(K)):
        raise ConfigError(src, key_k, f"expected a finite 3x3 camera matrix, got shape {K.shape}")
    if K[0, 0] <= 0 or K[1, 1] <= 0 or abs(K[2, 2] - 1.0) > 1e-9 or abs(K[1, 0]) > 1e-12 or np.any(np.abs(K[2, :2]) > 1e-12):
        raise ConfigError(src, key_k, "expected [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] with fx, fy > 0")
    d = tuple(float(x) for x in np.ravel(D))
    if not all(np.isfinite(d)):
        raise ConfigError(src, key_d, "expected finite distortion coefficients")
    if model == "fisheye" and len(d) != 4:
        raise ConfigError(src, key_d, f"fisheye model expects 4 coefficients (k1..k4), got {len(d)}")
    if model == "pinhole":
        if len(d) > 8 and not any(d[8:]):
            d = d[:8]  # ROS rational_polynomial sometimes pads with zeros
        if len(d) not in (0, 4, 5, 8):
            raise ConfigError(src, key_d, f"pinhole model expects 4, 5 or 8 coefficients, got {len(d)}")
    try:
        return CameraModel(
            name=name, model=model, width_px=int(w), height_px=int(h),  # type: ignore[arg-type]
            fx_px=float(K[0, 0]), fy_px=float(K[1, 1]), cx_px=float(K[0, 2]), cy_px=float(K[1, 2]), dist=d,
        )
    except ValueError as err:
        raise ConfigError(src, key_d, str(err)) from None


def _load_opencv(p: Path, src: str, model: str | None, name: str | None) -> CameraModel:
    try:
        fs = cv2.FileStorage(str(p), cv2.FILE_STORAGE_READ)
    except (cv2.error, SystemError) as err:  # the binding wraps parse errors in SystemError
        msg = str(getattr(err, "__cause__", None) or err).strip().splitlines()
        raise ConfigError(src, "", f"not a readable OpenCV calibration file ({msg[-1] if msg else 'parse error'})") from None
    try:
        if not fs.isOpened():
            raise ConfigError(src, "", "not a readable OpenCV calibration file")

        def mat(key: str) -> np.ndarray:
            node = fs.getNode(key)
            if node.empty() or node.isNone():
                raise ConfigError(src, key, "missing required matrix")
            m = node.mat()
            if m is None:
                raise ConfigError(src, key, "expected an !!opencv-matrix")
            return np.asarray(m, dtype=float)

        def num(key: str) -> object:
            node = fs.getNode(key)
            if node.empty() or node.isNone():
                raise ConfigError(src, key, "missing required key")
            if not node.isInt() and not node.isReal():
                raise ConfigError(src, key, "expected a number")
            return node.real()

        K = mat("camera_matrix")
        D_node = fs.getNode("distortion_coefficients")
        D = np.zeros(0) if D_node.empty() else mat("distortion_coefficients")
        m = model
        for key in ("distortion_model", "camera_model", "model"):
            node = fs.getNode(key)
            if not node.empty() and node.isString():
                m = _model_from(node.string(), src, key)
                break
        if m is None and D.size == 4:
            # k1 k2 p1 p2 (pinhole) or k1..k4 (fisheye): guessing would be a silent wrong answer
            raise ConfigError(src, "distortion_coefficients",
                              "4 coefficients are ambiguous: add distortion_model: fisheye (or plumb_bob), "
                              "or pass the model explicitly")
        m = m or "pinhole"
        w, h = num("image_width"), num("image_height")
        nm = name or p.stem
        nnode = fs.getNode("camera_name")
        if not nnode.empty() and nnode.isString():
            nm = name or nnode.string()
        return _build(src, nm, m, w, h, K, D, "camera_matrix", "distortion_coefficients")
    finally:
        fs.release()


def _ros_matrix(data: dict, key: str, src: str, rows: int | None, cols: int | None) -> np.ndarray:
    node = data.get(key)
    if not isinstance(node, dict) or "data" not in node:
        raise ConfigError(src, key, "missing required matrix (mapping with rows, cols, data)")
    try:
        arr = np.asarray(node["data"], dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(src, f"{key}.data", "expected a list of numbers") from None
    r = node.get("rows", rows)
    c = node.get("cols", cols)
    try:
        return arr.reshape(int(r), int(c)) if r and c else arr
    except (TypeError, ValueError):
        raise ConfigError(src, key, f"rows x cols = {r} x {c} does not match {arr.size} values") from None


def _load_ros(data: dict, src: str, model: str | None, name: str | None) -> CameraModel:
    for key in ("image_width", "image_height", "camera_matrix"):
        if key not in data:
            raise ConfigError(src, key, "missing required key (not an OpenCV or ROS camera_info calibration?)")
    K = _ros_matrix(data, "camera_matrix", src, 3, 3)
    D = _ros_matrix(data, "distortion_coefficients", src, None, None) if "distortion_coefficients" in data else np.zeros(0)
    m = model
    if "distortion_model" in data:
        m = _model_from(data["distortion_model"], src, "distortion_model")
    m = m or "pinhole"
    nm = name or str(data.get("camera_name") or Path(src).stem)
    return _build(src, nm, m, data["image_width"], data["image_height"], K, D, "camera_matrix", "distortion_coefficients")
