"""ISO 8608 class of a profile: a waviness-2 fit of Gd(n0) to the slope PSD over a band.

The class comes from a fit of ``Gd(n) = Gd(n0) (n / n0)^-2`` to the profile's PSD over a
wavelength band (default 0.5-30 m), see :func:`fit_gd_n0`.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.signal

from road_id.errors import UserError
from road_id.model.iso8608 import N0_CYCLES_PER_M, WAVINESS
from road_id.roughness.profile import finite_runs, uniform_profile, warn_missing

DEFAULT_BAND_WAVELENGTH_M = (0.5, 30.0)
# PSD bins closer to Nyquist than this fraction are not used: anti-alias filtering and
# interpolation roll measured or resampled profiles off there.
NYQUIST_MARGIN = 0.8
# Lowest PSD bin used: 2 cycles per record. With the mean removed and a Hann window, the
# first bin is biased low; from the second bin on the estimate is unbiased for a white slope.
MIN_CYCLES_PER_RECORD = 2
MIN_PSD_BINS = 3


def check_band(band_wavelength_m: tuple[float, float]) -> tuple[float, float]:
    """(shortest, longest) wavelength in m, 0 < shortest < longest; UserError otherwise."""
    try:
        lo, hi = (float(v) for v in band_wavelength_m)
    except (TypeError, ValueError):
        raise UserError(
            f"band_wavelength_m must be two wavelengths in metres, got {band_wavelength_m!r}"
        ) from None
    if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 < lo < hi):
        raise UserError(
            f"band_wavelength_m must satisfy 0 < shortest < longest, got {band_wavelength_m!r}"
        )
    return lo, hi


def gd_bins(y: np.ndarray, dx: float, band: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
    """Per-bin estimates of Gd(n0) (m^3) and their weights for one stretch without gaps.

    The slope (first difference) of a waviness-2 road is white, so its periodogram has no
    leakage bias even at the lowest bins of a short record and needs no detrending beyond
    removing the mean slope (the profile's linear trend). Each bin's slope PSD is divided by
    the difference operator's gain ``(2 sin(pi n dx) / dx)^2`` and scaled by ``(n / n0)^2``.
    """
    slope = np.diff(y) / dx
    m = slope.size
    empty = (np.empty(0), np.empty(0))
    if m < 2 * MIN_PSD_BINS + 2:
        return empty
    slope = slope - slope.mean()
    win = scipy.signal.get_window("hann", m, fftbins=True)
    psd = 2.0 * dx * np.abs(np.fft.rfft(slope * win)) ** 2 / np.sum(win**2)
    n = np.fft.rfftfreq(m, dx)
    record = m * dx
    n_lo = max(1.0 / band[1], MIN_CYCLES_PER_RECORD / record)
    n_hi = min(1.0 / band[0], NYQUIST_MARGIN * 0.5 / dx)
    sel = (n >= n_lo * (1 - 1e-9)) & (n <= n_hi * (1 + 1e-9)) & (n > 0)
    if np.count_nonzero(sel) < MIN_PSD_BINS:
        return empty
    n = n[sel]
    gain = (2.0 * np.sin(np.pi * n * dx) / dx) ** 2
    gd_n0 = psd[sel] / gain * (n / N0_CYCLES_PER_M) ** WAVINESS
    # Weight 1/n: each octave of the band counts equally, as in a log-log fit.
    return gd_n0, 1.0 / n


def gd_uniform(y: np.ndarray, dx: float, band: tuple[float, float]) -> float | None:
    """Gd(n0) (m^3) pooled over the finite stretches of y (spacing dx m); None if unresolved."""
    vals, weights = [], []
    for a, b in finite_runs(y):
        v, w = gd_bins(y[a : b + 1], dx, band)
        vals.append(v)
        weights.append(w)
    if not vals or sum(w.size for w in weights) == 0:
        return None
    v, w = np.concatenate(vals), np.concatenate(weights)
    if v.size == 0:
        return None
    return float(np.sum(v * w) / np.sum(w))


def fit_gd_n0(
    distance_m: np.ndarray,
    elevation_m: np.ndarray,
    band_wavelength_m: tuple[float, float] = DEFAULT_BAND_WAVELENGTH_M,
) -> float:
    """ISO 8608 level Gd(n0) (m^3, n0 = 0.1 cycles/m) of a profile, fitted with waviness 2.

    Fits ``Gd(n) = Gd(n0) (n / n0)^-2`` to a Hann-windowed periodogram of the profile slope
    over the part of the wavelength band the record resolves: wavelengths from
    ``max(shortest, spacing / (0.5 * NYQUIST_MARGIN))`` to ``min(longest, record / 2)``
    (a 100 m segment thus uses 0.5-30 m at 0.25 m spacing but only from 1.25 m at 1 m spacing,
    a 40 m record only up to 20 m). The fit is the 1/n-weighted mean of the per-bin
    ``Gd(n) (n / n0)^2``, which is unbiased when the PSD follows waviness 2 and gives each
    octave equal weight. Stretches between missing samples are pooled.
    """
    band = check_band(band_wavelength_m)
    prof = uniform_profile(distance_m, {"profile": elevation_m}, 0.0)
    y = prof.tracks["profile"]
    warn_missing(prof.x, y, "profile", prof.hole)
    gd = gd_uniform(y, prof.dx, band)
    if gd is None:
        raise UserError(
            f"the profile ({prof.x[-1] - prof.x[0]:.3f} m at {prof.dx:.4g} m "
            f"spacing) is too short or too gappy to resolve the "
            f"{band[0]:g}-{band[1]:g} m band"
        )
    return gd
