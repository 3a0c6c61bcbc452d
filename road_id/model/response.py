"""Spectral response of the full car on a random two-track road (frequency domain, no simulation).

The four wheel inputs of a filtered-white-noise road are ``[L, R, L d, R d]`` with ``d`` the
rear delay ``exp(-j w wheelbase / u)`` and ``R = G L + N E`` (the completed coherence), so their
cross-spectral matrix is ``S_L (v1 v1^H + |N|^2 v2 v2^H)``. Body-acceleration PSDs follow as
``H S H^H``; their integrals are the RMS values a long simulation must reproduce.
"""

from __future__ import annotations

import numpy as np

from road_id.model.road import coherence_tf_distance, fwn_psd
from road_id.model.vehicle import Vehicle, body_acceleration_frf


def body_acceleration_psd(
    vehicle: Vehicle, gd_n0_m3: float, speed_mps: float, freq_hz: np.ndarray
) -> np.ndarray:
    """One-sided PSDs (F, 3) of [z5'', z6'', z7''] in (m/s^2)^2/Hz and (rad/s^2)^2/Hz."""
    f = np.asarray(freq_hz, dtype=float)
    n = f / speed_mps
    s_left = fwn_psd(n, gd_n0_m3) / speed_mps  # time-domain one-sided PSD of each track, m^2/Hz
    num, den = coherence_tf_distance()
    g = np.polyval(num, 2j * np.pi * n) / np.polyval(den, 2j * np.pi * n)
    d = np.exp(-2j * np.pi * f * vehicle.wheelbase_m / speed_mps)
    zero = np.zeros_like(g)
    v1 = np.stack([np.ones_like(g), g, d, g * d], axis=1)  # (F, 4)
    v2 = (
        np.stack([zero, np.ones_like(g), zero, d], axis=1)
        * np.sqrt(np.clip(1 - np.abs(g) ** 2, 0, None))[:, None]
    )
    H = body_acceleration_frf(vehicle, f)  # (F, 3, 4)
    r1 = np.einsum("fij,fj->fi", H, v1)
    r2 = np.einsum("fij,fj->fi", H, v2)
    return s_left[:, None] * (np.abs(r1) ** 2 + np.abs(r2) ** 2)


def body_acceleration_rms(
    vehicle: Vehicle,
    gd_n0_m3: float,
    speed_mps: float,
    max_freq_hz: float = 200.0,
    n_freq: int = 20_000,
) -> np.ndarray:
    """RMS of [z5'', z6'', z7''] on a filtered-white-noise road.

    It is the spectral integral up to ``max_freq_hz`` (Hz) on ``n_freq`` points.
    """
    f = np.linspace(1e-3, max_freq_hz, n_freq)
    return np.sqrt(np.trapezoid(body_acceleration_psd(vehicle, gd_n0_m3, speed_mps, f), f, axis=0))
