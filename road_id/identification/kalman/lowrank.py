"""The filter's covariance near a steady state, held as a low-rank deviation from it.

When the time-varying filter is close to the steady state of its speed bin, what is left of its
covariance's difference from it lies in a few slow, barely observed modes (the car's and the
road's long-wave level and attitude): ``P = P_ss + U D U'`` with U (n, r), r small. That
deviation obeys its own Riccati recursion through the steady filter's closed loop
``F = A (I - K_ss H)`` (the filtered deviation is ``(I - K_ss H) Delta~ (I - K_ss H)'``):

    Delta+ = F (Delta - Delta H' (S_ss + H Delta H')^-1 H Delta) F'

so a step costs ``F U`` (n^2 r) instead of the full ``A P A'`` (n^3), and the gains are exact
(the discarded eigen-components of the deviation are below ``DROP`` as correlations). The
filter is steady once the deviation is below its return tolerance everywhere.
"""

from __future__ import annotations

import numpy as np

from road_id.identification.kalman.smoother import _inverse
from road_id.identification.kalman.steady import StepModel

DROP = 1e-3  # eigen-components of the normalised deviation smaller than this are dropped
MAX_RANK = 16  # a deviation of higher rank stays in the full time-varying filter
REFACTOR_STEPS = 32  # steps between re-factorisations (keeps U well conditioned)


class LowRankDeviation:
    """``P_pred - P_ss = U D U'`` for the steady state of one speed bin ``model``.

    ``idx`` are the measured states, ``cols`` the published ones, ``R`` the measurements'
    direct noise; ``w`` the steady standard deviations (the normalisation of :meth:`size`).
    """

    def __init__(self, model: StepModel, U: np.ndarray, D: np.ndarray, idx, cols, R) -> None:
        self.U, self.D = U, D
        self.idx, self.cols, self.R = idx, cols, R
        self._read = np.r_[idx, cols]
        self.rebase(model)
        self.Uf = U
        self._steps = 0

    def rebase(self, model: StepModel) -> None:
        """Hold the same deviation from the steady state of ``model`` (a scheduled bin).

        The change of the steady state itself between neighbouring scheduled bins (0.5 % of
        speed apart) is not carried: the deviation is the filter's memory of its start or of
        a gap, which decays through the closed loop of whichever bin it is on.
        """
        idx, cols = self.idx, self.cols
        self.model = model
        self.w = np.sqrt(np.clip(np.diag(model.P), 1e-300, None))
        self.S_ss = model.P[np.ix_(idx, idx)] + np.diag(self.R)
        self._P_idx = model.P[:, idx]
        self._P_cols = model.P[np.ix_(cols, cols)]
        self._K_ss = model.K

    @classmethod
    def of(cls, P_pred: np.ndarray, model: StepModel, idx, cols, R) -> LowRankDeviation | None:
        """Return the deviation of ``P_pred`` from the steady state; None if not low rank."""
        w = np.sqrt(np.clip(np.diag(model.P), 1e-300, None))
        deviation = (P_pred - model.P) / np.outer(w, w)
        if np.count_nonzero(np.abs(np.linalg.eigvalsh(deviation)) > DROP) > MAX_RANK:
            return None  # (the eigenvalues alone: twice as fast, and most tries end here)
        lam, V = np.linalg.eigh(deviation)
        keep = np.abs(lam) > DROP
        if np.count_nonzero(keep) > MAX_RANK:
            return None
        return cls(model, w[:, None] * V[:, keep], np.diag(lam[keep]), idx, cols, R)

    def full(self) -> np.ndarray:
        """Return the a priori covariance ``P_ss + U D U'``."""
        return self.model.P + self.U @ self.D @ self.U.T

    def filtered(self) -> np.ndarray:
        """Return the last update's filtered covariance (before the transition to the next)."""
        m = self.model
        P_f = m.P - m.K @ m.P[self.idx]
        return P_f + self.Uf @ self.D @ self.Uf.T

    def size(self) -> float:
        """Largest element of the deviation, as a correlation (relative to the steady stds)."""
        Un = self.U / self.w[:, None]
        return float(np.max(np.abs(Un @ self.D @ Un.T))) if self.U.shape[1] else 0.0

    def update(self, nu: np.ndarray):
        """Measure every channel (innovation ``nu``); return (K, S^-1 nu, gain, cov) and advance.

        ``gain`` and ``cov`` are the a priori ``P[:, cols]`` and ``P[cols][:, cols]``.
        """
        m, U, D, k = self.model, self.U, self.D, self.idx.size
        Ur = U[self._read]  # rows of the measured, then the published states
        DUr = D @ Ur.T
        X = U @ DUr  # the deviation's columns of those states (n, m + 2)
        S_inv = _inverse(self.S_ss + Ur[:k] @ DUr[:, :k])
        K = (self._P_idx + X[:, :k]) @ S_inv
        gain = m.gain + X[:, k:]
        cov = self._P_cols + Ur[k:] @ DUr[:, k:]
        DHU = DUr[:, :k]
        self.D = D - DHU @ S_inv @ DHU.T
        self.Uf = U - self._K_ss @ Ur[:k]  # P_filt = P_ss,filt + Uf D Uf'
        self.U = m.A @ self.Uf
        self._steps += 1
        if self._steps % REFACTOR_STEPS == 0:
            self._refactor()
        return K, S_inv @ nu, gain, cov

    def _refactor(self) -> None:
        """Re-orthogonalise U and drop the components that have become negligible."""
        if not self.U.shape[1]:
            return
        Q, Rq = np.linalg.qr(self.U / self.w[:, None])
        lam, V = np.linalg.eigh(Rq @ (0.5 * (self.D + self.D.T)) @ Rq.T)
        keep = np.abs(lam) > DROP
        self.U = self.w[:, None] * (Q @ V[:, keep])
        self.D = np.diag(lam[keep])
