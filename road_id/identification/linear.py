"""Windowed linear inverse filters (ridge regression on a window of body accelerations).

A :class:`RidgeAccumulator` gathers the normal equations drive by drive (memory independent of
the amount of training data); :func:`solve_ridge` turns them into filter weights. Inputs are
standardised per channel before the penalty so that one ridge parameter suits all channels.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class RidgeAccumulator:
    """Running ``X'X``, ``X'y``, sums for centring, and the sample count."""

    n_features: int
    n_targets: int
    xtx: np.ndarray = field(init=False)
    xty: np.ndarray = field(init=False)
    x_sum: np.ndarray = field(init=False)
    y_sum: np.ndarray = field(init=False)
    y_sq: np.ndarray = field(init=False)
    count: int = 0

    def __post_init__(self) -> None:
        self.xtx = np.zeros((self.n_features, self.n_features))
        self.xty = np.zeros((self.n_features, self.n_targets))
        self.x_sum = np.zeros(self.n_features)
        self.y_sum = np.zeros(self.n_targets)
        self.y_sq = np.zeros(self.n_targets)

    def add(self, X: np.ndarray, y: np.ndarray) -> None:
        """Accumulate the sums of rows ``X`` (n, n_features) with targets ``y`` (n, n_targets)."""
        X = np.asarray(X, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64).reshape(X.shape[0], self.n_targets)
        self.xtx += X.T @ X
        self.xty += X.T @ y
        self.x_sum += X.sum(axis=0)
        self.y_sum += y.sum(axis=0)
        self.y_sq += (y**2).sum(axis=0)
        self.count += X.shape[0]

    def merged(self, other: "RidgeAccumulator") -> "RidgeAccumulator":
        """Return a new accumulator holding the sums of this one and ``other``."""
        out = RidgeAccumulator(self.n_features, self.n_targets)
        for name in ("xtx", "xty", "x_sum", "y_sum", "y_sq"):
            setattr(out, name, getattr(self, name) + getattr(other, name))
        out.count = self.count + other.count
        return out


@dataclass(frozen=True)
class RidgeSolution:
    """``y = X @ weights + intercept`` (weights in the raw feature units)."""

    weights: np.ndarray  # (n_features, n_targets)
    intercept: np.ndarray  # (n_targets,)
    alpha: float


def solve_ridge(acc: RidgeAccumulator, alpha: float) -> RidgeSolution:
    """Ridge solution with penalty ``alpha * trace(X'X) / n_features`` on standardised features."""
    if acc.count < 2:
        raise ValueError("ridge needs training samples")
    n = acc.count
    mean_x = acc.x_sum / n
    mean_y = acc.y_sum / n
    cov = acc.xtx - n * np.outer(mean_x, mean_x)
    cxy = acc.xty - n * np.outer(mean_x, mean_y)
    scale = np.sqrt(np.clip(np.diag(cov) / n, 1e-30, None))
    cov_s = cov / np.outer(scale, scale)
    cxy_s = cxy / scale[:, None]
    penalty = alpha * np.trace(cov_s) / cov_s.shape[0]
    w_s = np.linalg.solve(cov_s + penalty * np.eye(cov_s.shape[0]), cxy_s)
    weights = w_s / scale[:, None]
    return RidgeSolution(weights=weights, intercept=mean_y - mean_x @ weights, alpha=alpha)
