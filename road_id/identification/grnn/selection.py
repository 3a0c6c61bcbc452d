"""GRNN spread (model) selection: a held-out validation set or blocked K-fold cross-validation."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from road_id.identification.grnn.checks import check_candidates, is_int
from road_id.identification.grnn.regression import GRNN


def relative_rms_error(pred: np.ndarray, target: np.ndarray) -> float:
    """rms(pred - target) / rms(target), averaged over output columns (each counts alike)."""
    p = np.asarray(pred, dtype=np.float64)
    t = np.asarray(target, dtype=np.float64)
    if p.shape != t.shape:
        raise ValueError(f"prediction shape {p.shape} differs from target shape {t.shape}")
    p = p.reshape(len(p), -1)
    t = t.reshape(len(t), -1)
    rms_t = np.sqrt(np.mean(t * t, axis=0))
    if np.any(rms_t == 0):
        raise ValueError("relative RMS error undefined: a target column is all zero")
    return float(np.mean(np.sqrt(np.mean((p - t) ** 2, axis=0)) / rms_t))


def select_spread(
    model_factory: Callable[[float], GRNN],
    X_train: np.ndarray,
    y_train: np.ndarray,
    X_val: np.ndarray,
    y_val: np.ndarray,
    candidates: Sequence[float],
) -> tuple[float, dict[float, float]]:
    """Pick the spread with the lowest relative RMS error on a held-out validation set.

    ``model_factory(s)`` builds an unfitted model for candidate s (for an anisotropic kernel
    let it scale a base spread vector). Returns (best candidate, {candidate: score}).
    """
    cands = check_candidates(candidates)
    scores = {}
    for s in cands:
        pred = model_factory(s).fit(X_train, y_train).predict(X_val)
        scores[s] = relative_rms_error(pred, y_val)
    return min(scores, key=scores.__getitem__), scores


def contiguous_folds(
    n_samples: int, n_folds: int, gap: int = 0
) -> list[tuple[np.ndarray, np.ndarray]]:
    """(train_rows, validation_rows) for K folds over contiguous blocks of rows.

    Validation block i is rows [b_i, b_{i+1}) of ``np.array_split``; training is every other
    row except ``gap`` rows on each side of the block (set gap to the window length when rows
    are overlapping time windows, so no training window overlaps a validation window).
    """
    if not is_int(n_folds) or n_folds < 2:
        raise ValueError(f"n_folds must be an int >= 2, got {n_folds!r}")
    if not is_int(gap) or gap < 0:
        raise ValueError(f"gap must be a non-negative int, got {gap!r}")
    if n_samples < n_folds:
        raise ValueError(f"{n_samples} samples cannot make {n_folds} folds")
    folds = []
    for block in np.array_split(np.arange(n_samples), n_folds):
        lo, hi = int(block[0]), int(block[-1]) + 1
        train = np.concatenate(
            [np.arange(0, max(lo - gap, 0)), np.arange(min(hi + gap, n_samples), n_samples)]
        )
        if len(train) == 0:
            raise ValueError(f"gap {gap} leaves no training rows for the fold [{lo}, {hi})")
        folds.append((train, block))
    return folds


def select_spread_blocked_cv(
    model_factory: Callable[[float], GRNN],
    X: np.ndarray,
    y: np.ndarray,
    candidates: Sequence[float],
    n_folds: int = 5,
    *,
    gap: int = 0,
) -> tuple[float, dict[float, float]]:
    """Pick the spread by K-fold cross-validation over contiguous blocks of rows.

    Rows are overlapping time windows, so random folds would leak; see ``contiguous_folds``.
    The score of a candidate is the relative RMS error of all out-of-fold predictions pooled.
    Returns (best candidate, {candidate: score}).
    """
    cands = check_candidates(candidates)
    X = np.asarray(X)
    y = np.asarray(y)
    if len(X) != len(y):
        raise ValueError(f"X has {len(X)} rows but y has {len(y)}")
    folds = contiguous_folds(len(X), n_folds, gap)
    scores = {}
    for s in cands:
        pred = np.empty(y.shape, dtype=np.float64)
        for train, val in folds:
            pred[val] = model_factory(s).fit(X[train], y[train]).predict(X[val])
        scores[s] = relative_rms_error(pred, y)
    return min(scores, key=scores.__getitem__), scores
