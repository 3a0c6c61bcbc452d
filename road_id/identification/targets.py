"""What is identified: band-limited track elevation on a uniform distance grid.

Raw elevation is dominated by wavelengths over 30 m that barely move the body
(docs/identifiability.md section 1), so estimates and truth are compared, and published,
band-limited: a zero-phase Butterworth band-pass in distance, 0.5-30 m wavelength by default.
IRI lives inside that band.
"""

from __future__ import annotations

import numpy as np
from scipy import signal

DEFAULT_BAND_M = (0.5, 30.0)
DEFAULT_GRID_DX_M = 0.05
_ORDER = 4


def check_band(band_m: tuple[float, float], dx_m: float) -> tuple[float, float]:
    """Validate a (shortest, longest) wavelength band in m for a grid spacing dx_m."""
    short, long = (float(band_m[0]), float(band_m[1]))
    if not (0 < short < long):
        raise ValueError(f"band must be 0 < shortest < longest wavelength, got {band_m}")
    if short <= 2 * dx_m:
        raise ValueError(
            f"shortest wavelength {short} m must exceed twice the grid spacing {dx_m} m"
        )
    return short, long


def bandpass_sos(dx_m: float, band_m: tuple[float, float] = DEFAULT_BAND_M) -> np.ndarray:
    """Second-order sections of the band-pass (applied forward and backward: zero phase)."""
    short, long = check_band(band_m, dx_m)
    return signal.butter(
        _ORDER, [1.0 / long, 1.0 / short], btype="bandpass", fs=1.0 / dx_m, output="sos"
    )


def bandpass_distance(
    values: np.ndarray, dx_m: float, band_m: tuple[float, float] = DEFAULT_BAND_M
) -> np.ndarray:
    """Band-pass a profile (or columns of an (n, k) array) sampled every ``dx_m`` m, zero-phase."""
    return signal.sosfiltfilt(bandpass_sos(dx_m, band_m), np.asarray(values, dtype=float), axis=0)


def slope(values: np.ndarray, dx_m: float) -> np.ndarray:
    """Profile slope (m/m) by central differences."""
    return np.gradient(np.asarray(values, dtype=float), dx_m, axis=0)


def to_distance_grid(
    distance_m: np.ndarray,
    values: np.ndarray,
    dx_m: float = DEFAULT_GRID_DX_M,
    start_m: float | None = None,
    stop_m: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Resample time-sampled values (n,) or (n, k) at increasing ``distance_m`` on a uniform grid.

    Samples where the vehicle stands still (repeated distance) are averaged out by keeping the
    first of each run, so the grid is well defined at any speed profile.
    """
    d = np.asarray(distance_m, dtype=float)
    v = np.asarray(values, dtype=float)
    moving = np.concatenate([[True], np.diff(d) > 0])
    d, v = d[moving], v[moving]
    lo = d[0] if start_m is None else start_m
    hi = d[-1] if stop_m is None else stop_m
    grid = lo + dx_m * np.arange(int(np.floor((hi - lo) / dx_m + 1e-9)) + 1)
    if v.ndim == 1:
        return grid, np.interp(grid, d, v)
    return grid, np.column_stack([np.interp(grid, d, v[:, j]) for j in range(v.shape[1])])
