"""(4.13) fixed-delay calibration: the thesis's hand-held rotation test, automated, on rendered frames."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from estimation.attitude_history import AttitudeHistory
from sitl.camera import CameraSim
from vision import Frame, PadTracker
from vision.delay_calibration import estimate_fixed_delay


def test_recovers_the_true_camera_delay_from_a_rotation_test():
    true_delay = 0.04  # the camera's hidden capture-to-stamp delay
    sim = CameraSim("ueye752", "default", np.random.default_rng(2))
    trk = PadTracker.from_names("ueye752", "default")

    def att(t):  # held over the pad at 2 m, rolled and pitched by hand, no translation
        return Rotation.from_euler("yx", [math.radians(12) * math.sin(2 * math.pi * 0.7 * t + 0.5),
                                          math.radians(15) * math.sin(2 * math.pi * 1.0 * t)])

    hist = AttitudeHistory(capacity=2048)
    for k in range(0, 400):  # 100 Hz attitude for 4 s
        hist.add_rotation(k * 0.01, att(k * 0.01))
    stamps, poses = [], []
    for k in range(40):
        t_cap = 0.5 + k / 15.0
        img = sim.render_from_body(att(t_cap), np.array([0.0, 0.0, 2.0]), Rotation.identity(), np.zeros(3), t_s=t_cap)
        pose = trk.detect_camera(img, att(t_cap), None)
        assert pose is not None
        stamps.append(t_cap + true_delay)  # what the companion sees: stamped late
        poses.append(pose.t_c_m_m)
    est = estimate_fixed_delay(stamps, poses, hist.at, trk.R_q_c, trk.p_q_c_m)
    assert est.delay_s == pytest.approx(true_delay, abs=0.004)
    zero = est.spreads_m[0]
    assert est.spread_m < 0.2 * zero  # compensating with the wrong (undelayed) attitude smears P_r


def test_bad_input_is_a_clear_error():
    with pytest.raises(ValueError, match="at least 5"):
        estimate_fixed_delay([0.0, 1.0], [np.zeros(3)] * 2, lambda t: None, np.eye(3), np.zeros(3))
    with pytest.raises(ValueError, match="no candidate"):
        estimate_fixed_delay([float(i) for i in range(6)], [np.array([0, 0, 2.0])] * 6, lambda t: None,
                             np.eye(3), np.zeros(3))
