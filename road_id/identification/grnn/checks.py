"""Argument checks shared by the GRNN, its k-means summary and spread selection."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

#: How a clustered GRNN centre stands for its members (see ``GRNN``).
CLUSTER_MODELS = ("mean", "linear")


def is_int(v: object) -> bool:
    """Return True for a Python or numpy integer (bool excluded)."""
    return isinstance(v, (int, np.integer)) and not isinstance(v, bool)


def check_spread(spread: float | np.ndarray) -> float | np.ndarray:
    """Check kernel spreads: return a positive finite scalar (float) or 1-D array (copied)."""
    arr = np.asarray(spread, dtype=np.float64)
    if arr.ndim > 1 or arr.size == 0:
        raise ValueError(f"spread must be a positive scalar or a 1-D array, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise ValueError(f"spread must be positive and finite, got {spread!r}")
    return float(arr) if arr.ndim == 0 else arr.copy()


def spread_vector(spread: float | np.ndarray, d: int) -> np.ndarray:
    """Return the spread as one value per input dimension (d,)."""
    if isinstance(spread, float):
        return np.full(d, spread)
    if spread.shape != (d,):
        raise ValueError(f"anisotropic spread has {spread.size} values but X has {d} columns")
    return spread.copy()


def check_dtype(dtype: object) -> np.dtype:
    """np.float32 or np.float64 as a numpy dtype; ValueError otherwise."""
    try:
        dt = np.dtype(dtype)
    except TypeError:
        raise ValueError(f"dtype must be float32 or float64, got {dtype!r}") from None
    if dt not in (np.dtype(np.float32), np.dtype(np.float64)):
        raise ValueError(f"dtype must be float32 or float64, got {dt}")
    return dt


def check_candidates(candidates: Sequence[float]) -> list[float]:
    """Spread candidates as a non-empty list of positive finite floats."""
    cands = [float(c) for c in candidates]
    if not cands:
        raise ValueError("no spread candidates given")
    if not all(np.isfinite(c) and c > 0 for c in cands):
        raise ValueError(f"spread candidates must be positive and finite, got {cands}")
    return cands


def as_2d_float(X: np.ndarray, name: str, allow_empty: bool = False) -> np.ndarray:
    """X as a float64 (rows, features) array; ValueError naming ``name`` otherwise."""
    arr = np.asarray(X, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[0] < (0 if allow_empty else 1) or arr.shape[1] < 1:
        raise ValueError(
            f"{name} must be a non-empty 2-D array (rows, features), got shape {arr.shape}"
        )
    return arr


def check_finite(a: np.ndarray, name: str) -> None:
    """ValueError naming the first row of the 2-D array ``a`` with a NaN or Inf."""
    bad = ~np.all(np.isfinite(a), axis=1)
    if np.any(bad):
        rows = np.flatnonzero(bad)
        raise ValueError(f"{name} holds NaN or Inf in {len(rows)} row(s), first at row {rows[0]}")
