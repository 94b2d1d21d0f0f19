"""ArduPilot Copter's lean clip on external attitude targets (GUIDED / GUIDED_NOGPS angle control).

Copter turns the SET_ATTITUDE_TARGET quaternion into Euler roll, pitch and yaw,
and when ``norm(roll, pitch)`` exceeds ANGLE_MAX scales roll and pitch by the
same ratio (ModeGuided::angle_control_run; yaw is kept).  A companion that
plans with a steeper lean is then flown by a weaker vehicle than it models, so
the simulator does the same.  The ratio is the same in ENU/FLU as in NED/FRD
(the frame change maps roll to roll and pitch to -pitch), so it is done here in
the simulator's ENU/FLU quaternions.  PX4 offboard attitude has no such clip.
"""

from __future__ import annotations

import math

from .nav import _from_euler_zyx, _yaw

Quat = tuple[float, float, float, float]  # (w, x, y, z), R_e_q


def clip_lean(q: Quat, max_lean_rad: float) -> Quat:
    """``q`` with its Euler roll and pitch scaled so that ``hypot(roll, pitch) <= max_lean_rad``."""
    w, x, y, z = q
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    lean = math.hypot(roll, pitch)
    if lean <= max_lean_rad:
        return q
    r = max_lean_rad / lean
    return _from_euler_zyx(_yaw(q), pitch * r, roll * r)


__all__ = ["clip_lean"]
