"""A scipy ``Rotation`` from one quaternion, without scipy's per-call array-API dispatch.

``Rotation.from_quat`` spends most of its ~15-30 us on array-namespace detection and
dtype promotion (``array_namespace``, ``xp_promote``, ``atleast_nd``) before its
compiled backend normalises the quaternion.  The simulator builds a Rotation from a
plain float quaternion tens of times per simulated second (the autopilot's
``NavState``, true vehicle / camera / pad poses), so :func:`rotation_from_quat_wxyz`
calls that same backend on a float64 ``(1, 4)`` array directly and fills in the
object as ``Rotation.__init__`` does for a single NumPy quaternion.  The result is
the same object, bit for bit: the same normalisation code runs on the same numbers.

This touches scipy internals (``_quat``, ``_single``, ``_xp``, ``_backend``), so at
import the fast path is checked against ``Rotation.from_quat`` on a few quaternions
(stored quaternion, matrix, composition, inverse, ``apply``); if scipy's internals
differ from what is expected, every call falls back to the public constructor.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

__all__ = ["rotation_from_quat_wxyz", "FAST_PATH"]


def _public(w: float, x: float, y: float, z: float) -> Rotation:
    return Rotation.from_quat([x, y, z, w])


def _probe() -> tuple[object, object] | None:
    """(xp, backend) that ``Rotation`` uses for a single NumPy quaternion, or None if unusable."""
    try:
        ref = Rotation.from_quat([0.0, 0.0, 0.0, 1.0])
        xp, backend = ref._xp, ref._backend
        if not (ref._single is True and getattr(ref._quat, "shape", None) == (1, 4)
                and callable(getattr(backend, "from_quat", None))):
            return None
        return xp, backend
    except Exception:  # noqa: BLE001 - any surprise in scipy's internals means: use the public path
        return None


_PROBE = _probe()


def _fast(w: float, x: float, y: float, z: float) -> Rotation:
    xp, backend = _PROBE  # type: ignore[misc]
    rot = Rotation.__new__(Rotation)
    rot._xp = xp
    rot._single = True
    rot._backend = backend
    rot._quat = backend.from_quat(np.array([[x, y, z, w]], dtype=np.float64), normalize=True, copy=True,
                                  scalar_first=False)
    return rot


def _fast_path_agrees() -> bool:
    if _PROBE is None:
        return False
    try:
        v = np.array([[0.3, -1.2, 2.5], [1.0, 0.0, -0.5]])
        for q in ((1.0, 0.0, 0.0, 0.0), (0.7166, -0.0603, -0.0116, 0.6948), (-0.2, 0.9, 0.3, -0.1),
                  (2.0, 0.1, -0.3, 0.5)):  # the last one is not unit: both normalise it
            a, b = _fast(*q), _public(*q)
            c = Rotation.from_euler("xyz", [0.1, -0.4, 1.3])
            if not (isinstance(a, Rotation) and a.single and len(a.as_quat()) == 4
                    and np.array_equal(a.as_quat(), b.as_quat())
                    and np.array_equal(a.as_matrix(), b.as_matrix())
                    and np.array_equal((a * c).as_quat(), (b * c).as_quat())
                    and np.array_equal((c * a).as_quat(), (c * b).as_quat())
                    and np.array_equal(a.inv().as_quat(), b.inv().as_quat())
                    and np.array_equal(a.apply(v), b.apply(v))
                    and np.array_equal(a.as_euler("ZYX"), b.as_euler("ZYX"))):
                return False
        return True
    except Exception:  # noqa: BLE001
        return False


FAST_PATH: bool = _fast_path_agrees()


def rotation_from_quat_wxyz(w: float, x: float, y: float, z: float) -> Rotation:
    """``Rotation.from_quat([x, y, z, w])`` (normalised; scalar-first arguments), several times cheaper."""
    return _fast(w, x, y, z) if FAST_PATH else _public(w, x, y, z)
