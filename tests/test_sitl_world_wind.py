"""Dryden turbulence (MIL-F-8785C) and the wind field of the thesis simulation (4.3.1)."""

import math

import numpy as np
import pytest
from scipy import signal

from sitl.scenario import WindConfig
from sitl.wind import DrydenGust, WindField, dryden_params, dryden_psd


def _band_ratio(f, pxx, model, lo, hi, n_bands=4):
    """Ratio of the measured to the model PSD averaged in log-spaced bands over [lo, hi]."""
    edges = np.geomspace(lo, hi, n_bands + 1)
    out = []
    for a, b in zip(edges[:-1], edges[1:]):
        m = (f >= a) & (f < b)
        assert m.sum() >= 2
        out.append(pxx[m].mean() / model[m].mean())
    return np.array(out)


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_dryden_spectrum_matches_model_over_a_decade(axis):
    sigma = (1.2, 1.2, 0.5)
    length = (60.0, 60.0, 10.0)
    V, fs = 5.0, 10.0
    gust = DrydenGust(sigma, length, V, fs, np.random.default_rng(11))
    x = gust.generate(1_200_000)[:, axis]  # 33 h at 10 Hz: ~290 Welch segments
    f, pxx = signal.welch(x, fs=fs, nperseg=8192)
    model = dryden_psd(f, sigma[axis], length[axis], V, "uvw"[axis])
    f_c = V / (2 * math.pi * length[axis])  # the spectrum's corner frequency
    lo, hi = 0.5 * f_c, 5.0 * f_c  # one decade around the corner
    ratio = _band_ratio(f, pxx, model, lo, hi)
    assert np.all(np.abs(ratio - 1.0) < 0.20), ratio
    # and the variance is the configured intensity
    assert x.std() == pytest.approx(sigma[axis], rel=0.15)


def test_dryden_psd_integrates_to_sigma_squared():
    f = np.linspace(0, 200, 2_000_001)
    for ax in "uvw":
        p = dryden_psd(f, 0.7, 30.0, 4.0, ax)
        assert np.trapezoid(p, f) == pytest.approx(0.49, rel=0.01)


def test_mil_f_8785c_low_altitude_parameters():
    (su, sv, sw), (lu, lv, lw) = dryden_params(w20_mps=10.0, altitude_m=10.0)
    assert sw == pytest.approx(1.0)
    h_ft = 10.0 / 0.3048
    assert su == pytest.approx(1.0 / (0.177 + 0.000823 * h_ft) ** 0.4)
    assert lw == pytest.approx(10.0, rel=1e-9)
    assert lu == pytest.approx(h_ft / (0.177 + 0.000823 * h_ft) ** 1.2 * 0.3048)
    assert su == sv and lu == lv


def test_wind_field_mean_is_the_base_and_gusts_are_aligned_with_it():
    cfg = WindConfig(base_e_mps=(3.0, -4.0, 0.2), sigma_uvw_mps=(1.0, 0.3, 0.5), length_uvw_m=(20.0, 20.0, 5.0))
    wf = WindField(cfg, 50.0, np.random.default_rng(3))
    w = np.array([wf.at(k) for k in range(200_000)])
    assert w.mean(axis=0) == pytest.approx([3.0, -4.0, 0.2], abs=0.15)
    d = np.array([3.0, -4.0]) / 5.0
    along = (w[:, :2] - [3.0, -4.0]) @ d
    across = (w[:, :2] - [3.0, -4.0]) @ np.array([-d[1], d[0]])
    assert along.std() == pytest.approx(1.0, rel=0.15)
    assert across.std() == pytest.approx(0.3, rel=0.15)
    assert w[:, 2].std() == pytest.approx(0.5, rel=0.15)


def test_no_turbulence_is_constant_wind():
    wf = WindField(WindConfig(base_e_mps=(1.0, 2.0, 0.0)), 500.0, np.random.default_rng(0))
    assert wf.at(0) == (1.0, 2.0, 0.0) and wf.at(12345) == (1.0, 2.0, 0.0)


def test_wind_is_deterministic_per_seed():
    cfg = WindConfig(base_e_mps=(3.0, -4.0, 0.2), w20_mps=5.0)
    a = WindField(cfg, 500.0, np.random.default_rng(9))
    b = WindField(cfg, 500.0, np.random.default_rng(9))
    assert [a.at(k) for k in range(3000)] == [b.at(k) for k in range(3000)]


def test_log_law_shear_slows_the_wind_near_the_ground():
    cfg = WindConfig(base_e_mps=(6.0, -2.0, 0.1), shear_z0_m=0.03, shear_ref_height_m=10.0)
    wf = WindField(cfg, 500.0, np.random.default_rng(0))
    assert wf.at_height(0, 10.0) == pytest.approx((6.0, -2.0, 0.1))
    f1 = math.log(1.0 / 0.03) / math.log(10.0 / 0.03)
    assert wf.at_height(0, 1.0) == pytest.approx((6.0 * f1, -2.0 * f1, 0.1))
    assert 0.55 < f1 < 0.65
    assert wf.at_height(0, 0.0)[0] > 0.0  # clipped, never reversed
    assert WindField(WindConfig(base_e_mps=(6.0, 0.0, 0.0)), 500.0, np.random.default_rng(0)).at_height(0, 1.0)[0] == 6.0


def test_world_feels_the_sheared_wind_at_its_height():
    from sitl.scenario import Scenario, StartConfig, TargetConfig
    from sitl.world import World

    sc = Scenario(start=StartConfig(mode="airborne", p_e_m=(0.0, 0.0, 2.0)), target=TargetConfig(p0_e_m=(99.0, 0, 0)),
                  wind=WindConfig(base_e_mps=(5.0, 0.0, 0.0), shear_z0_m=0.03))
    w = World(sc, 1)
    w.step(0.01)
    f = math.log(2.0 / 0.03) / math.log(10.0 / 0.03)
    assert w.truth().wind_e_mps[0] == pytest.approx(5.0 * f, rel=1e-3)
