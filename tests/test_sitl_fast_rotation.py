"""sitl.fast_rotation: the same Rotation as scipy's public constructor, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import sitl.fast_rotation as fr


def _quats(n: int = 200) -> np.ndarray:
    rng = np.random.default_rng(7)
    q = rng.normal(size=(n, 4))
    q[: n // 2] /= np.linalg.norm(q[: n // 2], axis=1, keepdims=True)  # unit and non-unit input
    return q


def test_fast_path_is_active_on_this_scipy() -> None:
    # if this fails, scipy's Rotation internals changed: results stay right (public fallback), only slower
    assert fr.FAST_PATH


@pytest.mark.parametrize("fast", [True, False])
def test_same_rotation_as_from_quat(monkeypatch: pytest.MonkeyPatch, fast: bool) -> None:
    monkeypatch.setattr(fr, "FAST_PATH", fast and fr.FAST_PATH)
    v = np.array([[1.0, -2.0, 0.5], [0.0, 0.3, 9.0]])
    other = Rotation.from_euler("ZYX", [0.4, -0.1, 0.2])
    for w, x, y, z in _quats():
        a = fr.rotation_from_quat_wxyz(w, x, y, z)
        b = Rotation.from_quat([x, y, z, w])
        assert a.single and isinstance(a, Rotation)
        assert np.array_equal(a.as_quat(), b.as_quat())
        assert np.array_equal(a.as_matrix(), b.as_matrix())
        assert np.array_equal(a.apply(v), b.apply(v))
        assert np.array_equal((a * other).as_quat(), (b * other).as_quat())
        assert np.array_equal(a.inv().as_rotvec(), b.inv().as_rotvec())


def test_numpy_scalars_and_zero_norm() -> None:
    q = np.array([0.9, 0.1, -0.2, 0.3])
    a = fr.rotation_from_quat_wxyz(q[0], q[1], q[2], q[3])
    assert np.array_equal(a.as_quat(), Rotation.from_quat(q[[1, 2, 3, 0]]).as_quat())
    with pytest.raises(ValueError):  # as the public constructor: a zero quaternion is not a rotation
        Rotation.from_quat([0.0, 0.0, 0.0, 0.0])
    with pytest.raises(ValueError):
        fr.rotation_from_quat_wxyz(0.0, 0.0, 0.0, 0.0)
