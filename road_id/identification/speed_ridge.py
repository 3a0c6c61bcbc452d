"""The ``ridge`` identifier: windowed linear inverse filters per training speed.

One ridge filter (+-1.5 s window by default) per training speed, its outputs interpolated in
speed; also the first stage of the default projected GRNN
(:mod:`road_id.identification.estimators`). Design and measured figures:
docs/identifiers/ridge.md.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from road_id.identification.dataset import PreparedDrive, TrainingDrives
from road_id.identification.features import (
    Decimated,
    FeatureConfig,
    apply_window_filter,
    window_matrix,
    window_valid,
)
from road_id.identification.linear import RidgeAccumulator, RidgeSolution, solve_ridge
from road_id.identification.profile import EstimateSamples


def _tracks_from_avg(avg: np.ndarray) -> np.ndarray:
    """Without roll the tracks are not separable: both tracks carry the axle average."""
    return np.column_stack([avg, avg, avg])


def _valid_rows(dec: Decimated, config: FeatureConfig) -> np.ndarray:
    """Return the samples whose whole window is valid, taken while moving.

    A standing car sees no new road.
    """
    return window_valid(dec.valid, config) & (dec.speed_mps > 0.5)


@dataclass
class SpeedRidge:
    """Ridge window filters per training speed (m/s), linearly interpolated in speed."""

    config: FeatureConfig
    speeds_mps: np.ndarray  # (S,) ascending
    weights: np.ndarray  # (S, F, 3)
    intercepts: np.ndarray  # (S, 3)
    alphas: np.ndarray  # (S,)

    method = "ridge"
    uses_more_drives: ClassVar[bool] = False  # fit() calls drives.more()
    separates_tracks: ClassVar[bool] = True
    row_subset: ClassVar[bool] = False

    @classmethod
    def fit(cls, drives: TrainingDrives) -> "SpeedRidge":
        """Train one filter per speed on the first drives, penalties chosen on validation."""
        return train_speed_ridge(drives.first, drives.validation, drives.config)

    def projections(self, dec: Decimated) -> np.ndarray:
        """Return the filter outputs (S, n, 3) of the speeds' filters.

        Filters no sample's speed needs are left at 0.
        """
        needed = self._needed(dec.speed_mps)
        out = np.zeros((self.speeds_mps.size, dec.acc.shape[0], 3))
        for i in needed:
            out[i] = (
                apply_window_filter(dec.acc, self.weights[i], self.config) + self.intercepts[i]
            )
        return out

    def _needed(self, speed: np.ndarray) -> list[int]:
        s = self.speeds_mps
        if s.size == 1:
            return [0]
        pos = np.interp(speed[np.isfinite(speed)], s, np.arange(s.size))
        lo = np.clip(np.floor(pos).astype(int), 0, s.size - 2)
        return sorted(set(lo.tolist()) | set((lo + 1).tolist()))

    def interpolate(
        self, per_speed: np.ndarray, speed: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Speed-interpolated outputs (n, 3) and a flag for speeds outside the trained range."""
        s = self.speeds_mps
        if s.size == 1:
            return per_speed[0], np.abs(speed - s[0]) > 0.1 * s[0]
        pos = np.interp(speed, s, np.arange(s.size))
        lo = np.clip(np.floor(pos).astype(int), 0, s.size - 2)
        frac = (pos - lo)[:, None]
        rows = np.arange(speed.size)
        out = (1 - frac) * per_speed[lo, rows] + frac * per_speed[lo + 1, rows]
        outside = (speed < s[0] * 0.95) | (speed > s[-1] * 1.05)
        return out, outside

    def valid_rows(self, dec: Decimated) -> np.ndarray:
        """Return the mask of samples with a whole valid window, taken while moving."""
        return _valid_rows(dec, self.config)

    def predict(self, dec: Decimated, rows: np.ndarray | None = None) -> EstimateSamples:
        """Estimate at every sample.

        ``rows`` is accepted for interface parity; linear filters are cheap.
        """
        value, outside = self.interpolate(self.projections(dec), dec.speed_mps)
        if not self.config.use_roll:
            value = _tracks_from_avg(value[:, 2])
        return EstimateSamples(
            value=value,
            sigma=np.zeros_like(value),
            valid=self.valid_rows(dec),
            out_of_distribution=outside,
        )

    def to_arrays(self) -> dict[str, np.ndarray]:
        """Return the arrays that a model file stores for this estimator."""
        return {
            "ridge_speeds_mps": self.speeds_mps,
            "ridge_weights": self.weights,
            "ridge_intercepts": self.intercepts,
            "ridge_alphas": self.alphas,
        }

    @classmethod
    def from_arrays(cls, config: FeatureConfig, arrays: dict[str, np.ndarray]) -> "SpeedRidge":
        """Rebuild the estimator from a model file's arrays; raise ValueError on bad shapes."""
        w = np.asarray(arrays["ridge_weights"], dtype=float)
        s = np.asarray(arrays["ridge_speeds_mps"], dtype=float)
        if (
            w.ndim != 3
            or w.shape[0] != s.size
            or w.shape[1] != config.n_features
            or w.shape[2] != 3
        ):
            raise ValueError(
                f"ridge weights have shape {w.shape}, expected ({s.size}, {config.n_features}, 3)"
            )
        return cls(
            config=config,
            speeds_mps=s,
            weights=w,
            intercepts=np.asarray(arrays["ridge_intercepts"], dtype=float),
            alphas=np.asarray(arrays["ridge_alphas"], dtype=float),
        )


RIDGE_ALPHAS = (1e-5, 1e-4, 1e-3, 1e-2, 1e-1)


def _accumulate(
    drives: list[PreparedDrive], config: FeatureConfig, step: int = 1
) -> RidgeAccumulator:
    acc = RidgeAccumulator(config.n_features, 3)
    for d in drives:
        rows = np.arange(0, len(d), step)
        X, ok = window_matrix(d.dec.acc, d.dec.valid, config, rows)
        acc.add(X[ok], d.target_band[rows[ok]])
    return acc


def _ridge_error(sol: RidgeSolution, drives: list[PreparedDrive], config: FeatureConfig) -> float:
    num = den = 0.0
    for d in drives:
        pred = apply_window_filter(d.dec.acc, sol.weights, config) + sol.intercept
        ok = _valid_rows(d.dec, config)
        cols = [0, 1, 2] if config.use_roll else [2]
        num += np.sum((pred[ok][:, cols] - d.target_band[ok][:, cols]) ** 2)
        den += np.sum(d.target_band[ok][:, cols] ** 2)
    return float(np.sqrt(num / den))


def train_speed_ridge(
    train: dict[float, list[PreparedDrive]],
    validation: dict[float, list[PreparedDrive]],
    config: FeatureConfig,
    alphas: tuple[float, ...] = RIDGE_ALPHAS,
) -> SpeedRidge:
    """Train one ridge filter per speed.

    Each speed's penalty is chosen on that speed's validation drives.
    """
    speeds = sorted(train)
    weights, intercepts, chosen = [], [], []
    for u in speeds:
        acc = _accumulate(train[u], config)
        best = min(
            (solve_ridge(acc, a) for a in alphas),
            key=lambda sol: _ridge_error(sol, validation[u], config),
        )
        weights.append(best.weights)
        intercepts.append(best.intercept)
        chosen.append(best.alpha)
    return SpeedRidge(
        config=config,
        speeds_mps=np.array(speeds),
        weights=np.stack(weights),
        intercepts=np.stack(intercepts),
        alphas=np.array(chosen),
    )
