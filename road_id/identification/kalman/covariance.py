"""The distance-stepped filter's full covariance: one step's time and measurement update.

The time-varying path of :class:`~.distance_smoother.DistanceKalman` propagates the full state
covariance P (n, n), ``[car and filter states (nv) | left track (M) | right track (M)]``.
A distance step's transition is dense only in its nv car rows: the road rows shift each track
by one cell (a new state ahead, ``rho`` times the frontmost one), and the process noise is zero
but in the car rows and at the two new road states (``StepModel.Q_car``, ``Q_new``). So
``A P A' + Q`` is two small products for the car rows, a gather for the road block and a mirror
image for the rest, exactly symmetric; the update subtracts ``W W'`` (``W W' = K S K'``), which
keeps it so. Small matrices make each numpy call's overhead the cost, not its arithmetic:
the fewer calls the better. See ``docs/identifiers/kalman.md`` (Throughput).
"""

from __future__ import annotations

import math

import numpy as np

from road_id.identification.kalman.steady import StepModel


class GridCovariance:
    """Time and measurement updates of the full covariance for ``nv`` car states, 2 x ``M`` road.

    ``rho`` is the road prior's correlation between neighbouring cells; ``idx`` the measured
    states when every channel is measured and ``R`` (idx.size,) their direct noise variances.
    """

    def __init__(self, nv: int, M: int, rho: float, idx: np.ndarray, R: np.ndarray) -> None:
        self.nv, self.M, self.rho = nv, M, rho
        self.n = nv + 2 * M
        self.new = (nv + M - 1, nv + 2 * M - 1)  # the new (frontmost) road state of each track
        one = np.r_[np.arange(1, M), M - 1]  # F: each road state's source in its track
        self._src = nv + np.r_[one, one + M]
        self._road = (self._src[:, None] * self.n + self._src[None, :]).ravel()  # F P F' gather
        mult = np.ones(2 * M)
        mult[[M - 1, 2 * M - 1]] = rho
        self._mult = np.outer(mult, mult)
        self.idx = np.asarray(idx)
        self._R = np.diag(R)

    def propagate(self, model: StepModel, P: np.ndarray) -> np.ndarray:
        """Return ``A P A' + Q`` (a new array) for a symmetric ``P``; exactly symmetric."""
        nv, n, M = self.nv, self.n, self.M
        A_car = model.A[:nv]
        Y = A_car @ P  # the car rows of A P
        out = np.empty((n, n))
        V = Y @ A_car.T
        car = out[:nv, :nv]
        np.add(V, V.T, out=car)
        car *= 0.5
        out[:nv, nv:] = Y[:, self._src]  # (A P F')
        l1, l2 = self.new
        out[:nv, l1] *= self.rho
        out[:nv, l2] *= self.rho
        out[:nv] += model.Q_car
        out[nv:, :nv] = out[:nv, nv:].T
        np.multiply(P.take(self._road).reshape(2 * M, 2 * M), self._mult, out=out[nv:, nv:])
        a, b, c, d = model.Q_new  # F P F' on the road block, and the new states' noise
        out[l1, l1] += a
        out[l1, l2] += b
        out[l2, l1] += c
        out[l2, l2] += d
        return out

    def update(
        self, P: np.ndarray, idx: np.ndarray, R: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Measure the states ``idx`` with noise variances ``R`` (default: all, at ``R``).

        ``P`` (the a priori covariance) becomes the a posteriori one in place,
        ``P - K S K'`` (the optimal gain's short form of the Joseph update, the same to
        rounding and half its cost), exactly symmetric. Returns the gain K (n, m) and S^-1.
        """
        PHt = P[:, idx]
        S = PHt[idx]
        S += self._R if R is None else np.diag(R)
        if idx.size == 2:  # closed forms: S^-1 and W = PHt L^-T for S = L L'
            (a, b), (_, d) = S.tolist()
            det = a * d - b * b
            S_inv = np.array([[d, -b], [-b, a]]) / det
            la = math.sqrt(a)
            lb = b / la
            ld = math.sqrt(d - lb * lb)
            L_inv_t = np.array([[1.0 / la, -lb / (la * ld)], [0.0, 1.0 / ld]])
        else:
            S_inv = np.linalg.inv(S)
            L_inv_t = np.linalg.inv(np.linalg.cholesky(S)).T
        K = PHt @ S_inv
        W = PHt @ L_inv_t
        P -= W @ W.T
        return K, S_inv
