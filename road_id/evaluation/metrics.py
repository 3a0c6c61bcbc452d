"""Accuracy figures of an estimate against ground truth (same grid, same band)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Score:
    """Relative RMS error ``rms(est - truth) / rms(truth)`` and Pearson correlation."""

    relative_rms_error: float
    correlation: float
    n: int

    def as_dict(self) -> dict[str, float]:
        """Return the score as a JSON-ready dict."""
        return {
            "relative_rms_error": self.relative_rms_error,
            "correlation": self.correlation,
            "n": self.n,
        }


def score(estimate: np.ndarray, truth: np.ndarray) -> Score:
    """Score finite pairs only; raises ValueError when fewer than 10 remain or truth is flat."""
    est = np.asarray(estimate, dtype=float).ravel()
    tru = np.asarray(truth, dtype=float).ravel()
    if est.shape != tru.shape:
        raise ValueError(f"estimate {est.shape} and truth {tru.shape} differ in shape")
    ok = np.isfinite(est) & np.isfinite(tru)
    if ok.sum() < 10:
        raise ValueError("fewer than 10 finite samples to score")
    est, tru = est[ok], tru[ok]
    rms_truth = np.sqrt(np.mean(tru**2))
    if rms_truth == 0:
        raise ValueError("truth is identically zero: relative error undefined")
    err = np.sqrt(np.mean((est - tru) ** 2)) / rms_truth
    corr = float(np.corrcoef(est, tru)[0, 1]) if np.std(est) > 0 else 0.0
    return Score(relative_rms_error=float(err), correlation=corr, n=int(ok.sum()))
