"""Test roads and references shared by the roughness tests."""

from __future__ import annotations

import numpy as np

from road_id.model.iso8608 import displacement_psd

V_IRI = 80.0 / 3.6


def iso_road(
    gd_n0: float, length_m: float, dx: float, seed: int, n_max: float | None = None
) -> tuple:
    """Harmonics h(x) = sum sqrt(2 Gd(n_i) dn) cos(2 pi n_i x + phi_i), by inverse FFT.

    Harmonics at n_i = i / length up to Nyquist (or n_max); random phases from ``seed``.
    """
    rng = np.random.default_rng(seed)
    n = int(round(length_m / dx))
    k = np.arange(n // 2 + 1)
    freq = k / (n * dx)
    amp = np.zeros(k.size)
    amp[1:-1] = np.sqrt(2.0 * displacement_psd(freq[1:-1], gd_n0) / (n * dx))
    if n_max is not None:
        amp[freq > n_max] = 0.0
    spectrum = 0.5 * n * amp * np.exp(1j * rng.uniform(0.0, 2.0 * np.pi, k.size))
    return np.arange(n) * dx, np.fft.irfft(spectrum, n)


def golden_slope_response(omega_rad_s: np.ndarray) -> np.ndarray:
    """(z_s - z_u) / z_road of the golden car, written from its two equations of motion.

    z_s'' = -k2 (z_s - z_u) - c (z_s' - z_u');
    mu z_u'' = k2 (z_s - z_u) + c (z_s' - z_u') - k1 (z_u - y)
    """
    k1, k2, c, mu = 653.0, 63.3, 6.0, 0.15
    s = 1j * omega_rad_s
    p = c * s + k2
    return -k1 * s**2 / ((mu * s**2 + p + k1) * (s**2 + p) - p**2)
