"""The smoother's backward recursion over a steady stretch, a block of steps at a time.

On consecutive steps of one speed bin at its steady state the backward information obeys the
time-invariant ``lam_i = G lam_{i+1} + H' c_i`` (``G = (A (I - K H))'``, ``c_i = S^-1 nu_i``).
Over a block of L <= ``BLOCK`` steps ending before a known ``lam_{b+1}`` it is

    lam_{b+1-p} = G^p lam_{b+1} + sum_{d < p} G^d H' c_{b+1-p+d}

two matrix products per block (the powers of G stacked, and a block-Toeplitz matrix of
``G^d H'``), instead of a loop of small products per step. Same numbers up to rounding.
"""

from __future__ import annotations

import numpy as np

BLOCK = 32  # steps per block


class SteadyBlocks:
    """Block matrices of one steady bin: its backward step ``G`` and published gain ``g``.

    ``G`` (n, n): the bin's backward step; ``idx`` (m,) the measured states (H selects them);
    ``gain`` (n, 2): ``P[:, cols]``, so a step's published correction is ``g' lam``. Only the
    block's first ``lam`` is formed in full; the corrections of its steps come from the
    products with ``g' G^p``.
    """

    def __init__(self, G: np.ndarray, idx: np.ndarray, gain: np.ndarray) -> None:
        n, m, B = G.shape[0], idx.size, BLOCK
        powers = [np.eye(n)]
        for _ in range(B):
            powers.append(G @ powers[-1])
        self.n, self.m = n, m
        self.power = np.stack(powers)  # G^p, p = 0..B
        # G^j H' side by side, j = 0..B-1: lam_a's data term is W[:, :L m] @ c (L m,)
        self.W = np.hstack([p[:, idx] for p in powers[:B]])
        # gain' G^(B - q) stacked (q = 0..B-1): the L powers L..1 are rows [2 (B - L):]
        self.out_rev = np.vstack([gain.T @ p for p in powers[B:0:-1]])
        gGH = [gain.T @ p[:, idx] for p in powers[:B]]  # g' G^d H' (2, m)
        T = np.zeros((B, 2, B, m))
        for t in range(B):
            for j in range(t, B):
                T[t, :, j, :] = gGH[j - t]
        self.toeplitz = T.reshape(2 * B, B * m)

    def run(self, c: np.ndarray, lam_next: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Corrections ``g' lam`` (L, 2) of L consecutive steps, and the first step's lam.

        ``c`` (L, m): each step's ``S^-1 nu`` in step order; ``lam_next``: the lam of the step
        after the last.
        """
        L = c.shape[0]
        out = np.empty((L, 2))
        top, lam, B, m = L, lam_next, BLOCK, self.m
        while top > 0:  # blocks from the last step backwards
            size = min(B, top)
            a = top - size
            cc = c[a:top].ravel()
            part = (
                self.out_rev[2 * (B - size) :] @ lam + self.toeplitz[: 2 * size, : size * m] @ cc
            )
            out[a:top] = part.reshape(size, 2)
            lam = self.power[size] @ lam + self.W[:, : size * m] @ cc
            top = a
        return out, lam


class ForwardBlocks:
    """The steady filter over a block of steps of one bin, as two matrix products.

    At the steady state, ``x_pred_{k+1} = F x_pred_k + A K y_k`` with ``F = A (I - K H)`` and
    ``y_k`` the scaled measurement. ``rows`` are the states read out at every step (the
    measured ones, for the innovation, then the published ones).
    """

    def __init__(self, A: np.ndarray, K: np.ndarray, G: np.ndarray, rows: np.ndarray) -> None:
        n, m, B = A.shape[0], K.shape[1], BLOCK
        F = np.ascontiguousarray(G.T)
        AK = A @ K
        powers = [np.eye(n)]
        for _ in range(B):
            powers.append(F @ powers[-1])
        self.n, self.m, self.r = n, m, rows.size
        self.power = np.stack(powers)
        self.read = np.vstack([p[rows] for p in powers[:B]])  # rows of F^t, t = 0..B-1
        FAK = [p @ AK for p in powers[:B]]  # F^d A K (n, m)
        self.W = np.hstack(FAK[::-1])  # F^(B-1) A K .. F^0 A K
        T = np.zeros((B, rows.size, B, m))
        for t in range(B):
            for j in range(t):
                T[t, :, j, :] = FAK[t - 1 - j][rows]
        self.toeplitz = T.reshape(B * rows.size, B * m)

    def run(self, x_pred: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return the read-out rows (L, r) of x_pred at L steps, and x_pred of the last one.

        ``x_pred``: the first step's prediction; ``y`` (L, m) the steps' scaled measurements.
        """
        L = y.shape[0]
        out = np.empty((L, self.r))
        B, m, r = BLOCK, self.m, self.r
        a = 0
        while a < L:
            size = min(B, L - a)
            yy = y[a : a + size].ravel()
            part = self.read[: size * r] @ x_pred + self.toeplitz[: size * r, : size * m] @ yy
            out[a : a + size] = part.reshape(size, r)
            if a + size == L:  # the last step's own prediction
                last = self.power[size - 1] @ x_pred
                if size > 1:
                    last = last + self.W[:, (B - size + 1) * m :] @ yy[: (size - 1) * m]
                return out, last
            x_pred = self.power[size] @ x_pred + self.W[:, (B - size) * m :] @ yy
            a += size
        return out, x_pred
