"""Wind: a constant vector plus Dryden turbulence (MIL-F-8785C), as in the thesis simulation (4.3.1).

Dryden spectra (one-sided, per rad/s of temporal frequency w, frozen
turbulence carried past at mean airspeed V)::

    Phi_u(w) = sigma_u^2 * 2 L_u / (pi V) / (1 + (L_u w / V)^2)
    Phi_v(w) = sigma_v^2 * L_v / (pi V) * (1 + 3 (L_v w / V)^2) / (1 + (L_v w / V)^2)^2
    Phi_w     as Phi_v with L_w, sigma_w

Each integrates to sigma^2 over 0..inf.  They are realised by shaping white
noise with the spectral factors H_u(s) = sigma_u sqrt(2 L_u / (pi V)) / (1 + s L_u / V)
and H_v(s) = sigma_v sqrt(L_v / (pi V)) (1 + sqrt(3) s L_v / V) / (1 + s L_v / V)^2,
discretised by the bilinear transform, and generated in vectorised blocks
(scipy.signal.lfilter with carried state), so the per-physics-step cost is an
array lookup.  u is along the mean wind direction, v across it (horizontal),
w vertical.

API::

    dryden_params(w20_mps, altitude_m) -> (sigma_uvw, length_uvw)   # MIL-F-8785C low altitude
    dryden_psd(f_hz, sigma, L, V, axis) -> one-sided PSD per Hz
    DrydenGust(sigma_uvw, length_uvw, V, rate_hz, rng).generate(n) -> (n, 3) u, v, w
    WindField(cfg, rate_hz, rng): .at(k) -> (e, n, u) wind at physics step k
                                  .at_height(k, h) -> same with log-law shear of the base wind
"""

from __future__ import annotations

import math

import numpy as np
from scipy import signal

from sitl.scenario import WindConfig

FT = 0.3048


def dryden_params(w20_mps: float, altitude_m: float) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """MIL-F-8785C low-altitude (h < 1000 ft) intensities and length scales (SI)."""
    h_ft = max(altitude_m / FT, 10.0)
    k = 0.177 + 0.000823 * h_ft
    sigma_w = 0.1 * w20_mps
    sigma_uv = sigma_w / k**0.4
    l_w = h_ft * FT
    l_uv = h_ft / k**1.2 * FT
    return (sigma_uv, sigma_uv, sigma_w), (l_uv, l_uv, l_w)


def dryden_psd(f_hz: np.ndarray, sigma: float, length_m: float, airspeed_mps: float, axis: str) -> np.ndarray:
    """One-sided Dryden PSD in (m/s)^2 / Hz at temporal frequency ``f_hz`` (axis 'u', 'v' or 'w')."""
    w = 2.0 * math.pi * np.asarray(f_hz, dtype=float)
    x = length_m * w / airspeed_mps
    if axis == "u":
        phi = sigma**2 * 2.0 * length_m / (math.pi * airspeed_mps) / (1.0 + x**2)
    else:
        phi = sigma**2 * length_m / (math.pi * airspeed_mps) * (1.0 + 3.0 * x**2) / (1.0 + x**2) ** 2
    return phi * 2.0 * math.pi  # per rad/s -> per Hz


class DrydenGust:
    """Three independent Dryden gust components at a fixed sample rate (seeded)."""

    def __init__(self, sigma_uvw: tuple[float, float, float], length_uvw: tuple[float, float, float],
                 airspeed_mps: float, rate_hz: float, rng: np.random.Generator) -> None:
        self.rate_hz = rate_hz
        self.rng = rng
        dt = 1.0 / rate_hz
        V = airspeed_mps
        self._filters: list[tuple[np.ndarray, np.ndarray]] = []
        for i, (s, L) in enumerate(zip(sigma_uvw, length_uvw)):
            T = L / V
            if i == 0:
                num = [s * math.sqrt(2.0 * L / (math.pi * V))]
                den = [T, 1.0]
            else:
                k = s * math.sqrt(L / (math.pi * V))
                num = [k * math.sqrt(3.0) * T, k]
                den = [T * T, 2.0 * T, 1.0]
            b, a = signal.bilinear(num, den, fs=rate_hz)
            self._filters.append((np.atleast_1d(b), np.atleast_1d(a)))
        # white noise with one-sided PSD 1 per rad/s: variance pi / dt
        self._noise_std = math.sqrt(math.pi / dt)
        self._zi: list[np.ndarray] = []
        # start in the stationary state: run a warm-up of ~5 correlation times
        for b, a in self._filters:
            self._zi.append(np.zeros(max(len(a), len(b)) - 1))
        warm = int(min(5.0 * max(length_uvw) / V * rate_hz, 200_000))
        if warm > 0:
            self.generate(warm)

    def generate(self, n: int) -> np.ndarray:
        """Next ``n`` samples, shape (n, 3): gusts along (u), across (v) the wind and vertical (w)."""
        white = self.rng.standard_normal((3, n)) * self._noise_std
        out = np.empty((n, 3))
        for i, (b, a) in enumerate(self._filters):
            y, self._zi[i] = signal.lfilter(b, a, white[i], zi=self._zi[i])
            out[:, i] = y
        return out


class WindField:
    """Wind in E at each physics step: base vector + Dryden gusts rotated into E (thesis 4.3.1).

    Gusts are generated in blocks of ``block`` steps; step k's value depends
    only on the seed and k, never on how a driver slices time.
    """

    def __init__(self, cfg: WindConfig, rate_hz: float, rng: np.random.Generator, block: int = 1024) -> None:
        self.cfg = cfg
        self.base = tuple(float(c) for c in cfg.base_e_mps)
        sigma, length = dryden_params(cfg.w20_mps, cfg.altitude_m)
        if cfg.sigma_uvw_mps is not None:
            sigma = cfg.sigma_uvw_mps
        if cfg.length_uvw_m is not None:
            length = cfg.length_uvw_m
        self.sigma_uvw = tuple(float(s) for s in sigma)
        self.length_uvw = tuple(float(L) for L in length)
        speed_h = math.hypot(self.base[0], self.base[1])
        self.airspeed_mps = cfg.airspeed_mps if cfg.airspeed_mps is not None else max(math.sqrt(sum(b * b for b in self.base)), 1.0)
        self.turbulent = max(self.sigma_uvw) > 0.0
        psi = math.atan2(self.base[1], self.base[0]) if speed_h > 1e-6 else 0.0
        self._c, self._s = math.cos(psi), math.sin(psi)
        self._block = block
        self._k0 = 0
        self._buf: list[tuple[float, float, float]] = []
        self._gust = DrydenGust(self.sigma_uvw, self.length_uvw, self.airspeed_mps, rate_hz, rng) if self.turbulent else None

    def at(self, k: int) -> tuple[float, float, float]:
        """Wind (E, m/s) at physics step ``k`` (k never decreases between calls)."""
        if self._gust is None:
            return self.base  # type: ignore[return-value]
        i = k - self._k0
        while i >= len(self._buf):
            self._k0 += len(self._buf)
            i = k - self._k0
            g = self._gust.generate(self._block)
            c, s = self._c, self._s
            e = self.base[0] + c * g[:, 0] - s * g[:, 1]
            n = self.base[1] + s * g[:, 0] + c * g[:, 1]
            u = self.base[2] + g[:, 2]
            self._buf = list(zip(e.tolist(), n.tolist(), u.tolist()))
        return self._buf[i]

    def shear_factor(self, height_m: float) -> float:
        """Log-law scale of the mean horizontal wind at ``height_m`` (1 at ``shear_ref_height_m``)."""
        z0 = self.cfg.shear_z0_m
        if z0 is None:
            return 1.0
        h = max(height_m, z0 * 1.5)  # the law diverges at the roughness length; keep it sane below
        return math.log(h / z0) / math.log(self.cfg.shear_ref_height_m / z0)

    def at_height(self, k: int, height_m: float) -> tuple[float, float, float]:
        """As :meth:`at`, with the base wind's horizontal part scaled by the log-law shear."""
        w = self.at(k)
        if self.cfg.shear_z0_m is None:
            return w
        f = self.shear_factor(height_m) - 1.0
        return (w[0] + f * self.base[0], w[1] + f * self.base[1], w[2])
