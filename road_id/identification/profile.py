"""An identified road profile: :class:`ProfileEstimate`, and how estimates get onto its grid.

A profile lies on a uniform distance grid of the front axle (0 at the first input sample, or the
odometry distance online). Stretches without a valid estimate (bad input samples, standstill,
window edges) are left out, never filled with NaN, and listed in ``gaps``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from road_id.identification.targets import bandpass_distance
from road_id.series import runs

DEFAULT_OUTPUT_DX_M = 0.1
# The per-point arrays of a ProfileEstimate, in its field order.
PROFILE_ARRAYS = (
    "distance_m",
    "time_s",
    "left_m",
    "right_m",
    "avg_m",
    "sigma_left_m",
    "sigma_right_m",
    "sigma_avg_m",
)


@dataclass
class EstimateSamples:
    """Per-identifier-sample estimates.

    ``value`` (n, 3) [left, right, avg] (m), ``sigma`` their 1-sigma (m), validity and
    out-of-distribution flags (n,).
    """

    value: np.ndarray
    sigma: np.ndarray
    valid: np.ndarray
    out_of_distribution: np.ndarray


@dataclass
class ProfileEstimate:
    """Front-track elevation estimates (m) at ``distance_m``; sigma columns are 1-sigma (m)."""

    distance_m: np.ndarray
    time_s: np.ndarray
    left_m: np.ndarray
    right_m: np.ndarray
    avg_m: np.ndarray
    sigma_left_m: np.ndarray
    sigma_right_m: np.ndarray
    sigma_avg_m: np.ndarray
    method: str
    tracks_separable: bool
    gaps: list[tuple[float, float]] = field(default_factory=list)
    out_of_distribution_fraction: float = 0.0
    # Share of the points where the linear car would need less than a tenth of its static tyre
    # load (a tyre probably in the air); set by identifiers that compute tyre loads.
    lift_off_fraction: float = 0.0

    def __len__(self) -> int:
        return self.distance_m.size

    @classmethod
    def concatenate(cls, parts: list["ProfileEstimate"]) -> "ProfileEstimate":
        """Join consecutive stretches of one identifier (gaps are not carried over)."""
        first = parts[0]
        return cls(
            *(np.concatenate([getattr(p, k) for p in parts]) for k in PROFILE_ARRAYS),
            method=first.method,
            tracks_separable=first.tracks_separable,
        )

    def subset(self, keep: np.ndarray) -> "ProfileEstimate":
        """Return the points where ``keep`` is True (gaps are not carried over)."""
        return ProfileEstimate(
            distance_m=self.distance_m[keep],
            time_s=self.time_s[keep],
            left_m=self.left_m[keep],
            right_m=self.right_m[keep],
            avg_m=self.avg_m[keep],
            sigma_left_m=self.sigma_left_m[keep],
            sigma_right_m=self.sigma_right_m[keep],
            sigma_avg_m=self.sigma_avg_m[keep],
            method=self.method,
            tracks_separable=self.tracks_separable,
            out_of_distribution_fraction=self.out_of_distribution_fraction,
            lift_off_fraction=self.lift_off_fraction,
        )


def samples_to_grid(
    distance_m: np.ndarray,
    time_s: np.ndarray,
    est: EstimateSamples,
    method: str,
    separable: bool,
    dx_m: float = DEFAULT_OUTPUT_DX_M,
) -> ProfileEstimate:
    """Resample per-sample estimates onto a uniform distance grid, dropping invalid stretches."""
    ok = (
        est.valid & np.all(np.isfinite(est.value), axis=1) & np.all(np.isfinite(est.sigma), axis=1)
    )
    moving = np.concatenate([[True], np.diff(distance_m) > 1e-9])
    ok &= moving
    cols: list[list[np.ndarray]] = [[] for _ in range(8)]
    gaps: list[tuple[float, float]] = []
    runs_ok = runs(ok)
    for k, (a, b) in enumerate(runs_ok):
        if b - a < 2:
            continue
        d = distance_m[a:b]
        lo = np.ceil(d[0] / dx_m - 1e-9) * dx_m
        grid = np.arange(lo, d[-1] + 1e-9, dx_m)
        cols[0].append(grid)
        cols[1].append(np.interp(grid, d, time_s[a:b]))
        for j in range(3):
            cols[2 + j].append(np.interp(grid, d, est.value[a:b, j]))
            cols[5 + j].append(np.interp(grid, d, est.sigma[a:b, j]))
    for (a0, b0), (a1, _) in zip(runs_ok[:-1], runs_ok[1:]):
        gaps.append((float(distance_m[b0 - 1]), float(distance_m[a1])))
    arrays = [np.concatenate(c) if c else np.empty(0) for c in cols]
    ood = float(np.mean(est.out_of_distribution[ok])) if ok.any() else 0.0
    return ProfileEstimate(
        *arrays,
        method=method,
        tracks_separable=separable,
        gaps=gaps,
        out_of_distribution_fraction=ood,
    )


def band_limit_raw(
    raw, band_m: tuple[float, float], dx_m: float, separable: bool, method: str = "kalman"
) -> ProfileEstimate:
    """Band-limit a raw (full-band) estimate on its distance grid onto a ``dx_m`` (m) grid."""
    d = np.asarray(raw.distance_m)
    keep = np.concatenate([[True], np.diff(d) > 1e-9])
    d = d[keep]
    grid = np.arange(np.ceil(d[0] / dx_m) * dx_m, d[-1] + 1e-9, dx_m)

    def on_grid(values: np.ndarray) -> np.ndarray:
        return np.interp(grid, d, np.asarray(values, dtype=float)[keep])

    filtered = bandpass_distance(
        np.column_stack([on_grid(raw.left_m), on_grid(raw.right_m)]), dx_m, band_m
    )
    missing = (
        on_grid(np.asarray(getattr(raw, "missing", np.zeros(len(raw.distance_m))), dtype=float))
        > 0
    )
    ok = ~missing
    gaps = [
        (float(grid[max(a - 1, 0)]), float(grid[min(b, grid.size - 1)])) for a, b in runs(missing)
    ]
    left, right = filtered[ok, 0], filtered[ok, 1]
    return ProfileEstimate(
        distance_m=grid[ok],
        time_s=on_grid(raw.time_s)[ok],
        left_m=left,
        right_m=right,
        avg_m=0.5 * (left + right),
        sigma_left_m=on_grid(raw.sigma_left_m)[ok],
        sigma_right_m=on_grid(raw.sigma_right_m)[ok],
        sigma_avg_m=on_grid(raw.sigma_avg_m)[ok],
        method=method,
        tracks_separable=separable,
        gaps=gaps,
    )
