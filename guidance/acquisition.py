"""Target acquisition (3.11)-(3.14) and the search pattern about the target's GPS estimate.

The reference is the target's estimated GPS position plus a search offset
(zero until the pad has stayed unseen for ``search_after_s`` near the GPS
target); the desired velocity, used by the derivative term and by the drag
feed-forward (3.3), is the target's estimated velocity.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from guidance.inversion import tilted_drag_feedforward
from guidance.params import AcquisitionParams
from guidance.pid import Pid2


def expanding_square(s_m: float, spacing_m: float) -> np.ndarray:
    """Offset after travelling ``s_m`` along an expanding square (legs 1,1,2,2,3,3 ... x spacing)."""
    if spacing_m <= 0 or s_m <= 0:
        return np.zeros(2)
    dirs = ((1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0))
    pos = np.zeros(2)
    k = 0
    rem = s_m
    while True:
        leg = spacing_m * (k // 2 + 1)
        d = np.array(dirs[k % 4])
        if rem <= leg:
            return pos + d * rem
        pos = pos + d * leg
        rem -= leg
        k += 1


def _spiral_arc(theta: float, b: float) -> float:
    """Exact arc length of r = b theta from the centre."""
    return 0.5 * b * (theta * math.sqrt(1.0 + theta * theta) + math.asinh(theta))


def spiral(s_m: float, spacing_m: float) -> np.ndarray:
    """Archimedean spiral r = spacing * theta / 2 pi, parametrised by its exact arc length."""
    if spacing_m <= 0 or s_m <= 0:
        return np.zeros(2)
    b = spacing_m / (2 * math.pi)
    theta = math.sqrt(2.0 * s_m / b)  # large-theta guess, then Newton on the exact length
    for _ in range(30):
        f = _spiral_arc(theta, b) - s_m
        theta = max(0.0, theta - f / (b * math.sqrt(1.0 + theta * theta)))
        if abs(f) < 1e-9:
            break
    r = b * theta
    return np.array([r * math.cos(theta), r * math.sin(theta)])


def pattern_radius_length(pattern: str, spacing_m: float, radius_m: float) -> float:
    """Arc length after which the pattern has reached ``radius_m`` (then it restarts)."""
    if spacing_m <= 0:
        return math.inf
    if pattern == "spiral":
        b = spacing_m / (2 * math.pi)
        return _spiral_arc(radius_m / b, b)
    n = max(1, int(math.ceil(2 * radius_m / spacing_m)))
    return spacing_m * n * (n + 1)  # legs 1,1,2,2,...,n,n


@dataclass
class AcquisitionController:
    params: AcquisitionParams
    mass_kg: float
    drag_coeff_e: np.ndarray
    pid: Pid2 = field(init=False)
    search_s_m: float = 0.0
    searching: bool = False
    unseen_near_s: float = 0.0

    def __post_init__(self) -> None:
        p = self.params
        self.pid = Pid2(p.k_e_p, p.k_e_i, p.k_e_d, p.integrator_limit_mps2)

    def reset_search(self) -> None:
        self.search_s_m, self.searching, self.unseen_near_s = 0.0, False, 0.0

    def spacing(self, height_m: float) -> float:
        p = self.params
        if p.search_spacing_m > 0:
            return p.search_spacing_m
        half = math.radians(min(p.camera_fov_deg, 170.0) / 2.0)
        return max(0.5, 0.7 * 2.0 * max(height_m, 1.0) * math.tan(half))

    def search_offset(self, dt_s: float, dist_to_ref_m: float, height_m: float) -> np.ndarray:
        """Advance the search (only while the pad is unseen) and give the current offset in E."""
        p = self.params
        if p.search_pattern == "none":
            return np.zeros(2)
        if not self.searching:
            if dist_to_ref_m < p.search_start_radius_m:
                self.unseen_near_s += dt_s
            if self.unseen_near_s >= p.search_after_s:
                self.searching = True
            return np.zeros(2)
        spacing = self.spacing(height_m)
        self.search_s_m += p.search_speed_mps * dt_s
        if self.search_s_m > pattern_radius_length(p.search_pattern, spacing, p.search_max_radius_m):
            self.search_s_m = 0.0
        f = spiral if p.search_pattern == "spiral" else expanding_square
        return f(self.search_s_m, spacing)

    def update(
        self,
        dt_s: float,
        p_q_e: np.ndarray,
        v_q_e: np.ndarray,
        p_s_e: np.ndarray,
        v_s_e: np.ndarray,
        offset_e: np.ndarray,
        wind_e: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """(3.11)-(3.13): desired E acceleration (before R̄_psi of 3.14) and the error e_E."""
        p_ref = np.asarray(p_s_e, dtype=float)[:2] + offset_e
        v_ref = np.asarray(v_s_e, dtype=float)[:2]
        e = p_ref - np.asarray(p_q_e, dtype=float)[:2]  # (3.11)
        de = v_ref - np.asarray(v_q_e, dtype=float)[:2]
        u = self.pid.update(dt_s, e, de, integrate=float(np.hypot(*e)) < self.params.integrate_below_m)  # (3.12)-(3.13)
        v_air = v_ref if wind_e is None else v_ref - np.asarray(wind_e, dtype=float)[:2]
        u_f = tilted_drag_feedforward(v_air, self.drag_coeff_e, self.mass_kg)  # (3.3) at the target's velocity
        return u + u_f, e
