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
    """The stacked powers of ``G`` and the block-Toeplitz ``G^d H'`` of one steady bin.

    ``G`` (n, n): the bin's backward step; ``idx`` (m,) the measured states (H selects them).
    """

    def __init__(self, G: np.ndarray, idx: np.ndarray) -> None:
        n, m, B = G.shape[0], idx.size, BLOCK
        powers = [np.eye(n)]
        for _ in range(B):
            powers.append(G @ powers[-1])
        self.n, self.m = n, m
        # rev[q] = G^(B - q): the L powers L..1 of a block of L are rev[B - L:], contiguous.
        self.rev = np.ascontiguousarray(np.stack(powers[B:0:-1]))
        GH = [p[:, idx] for p in powers[:B]]  # G^d H' (n, m)
        T = np.zeros((B, n, B, m))
        for t in range(B):
            for j in range(t, B):
                T[t, :, j, :] = GH[j - t]
        self.toeplitz = T.reshape(B * n, B * m)

    def run(self, c: np.ndarray, lam_next: np.ndarray) -> np.ndarray:
        """Return lam (L, n) of L consecutive steps (rows in step order) given ``lam_{b+1}``.

        ``c`` (L, m): each step's ``S^-1 nu``.
        """
        L = c.shape[0]
        out = np.empty((L, self.n))
        top = L
        lam = lam_next
        while top > 0:  # blocks from the last step backwards
            size = min(BLOCK, top)
            a = top - size
            powers = self.rev[BLOCK - size :].reshape(size * self.n, self.n)
            part = (
                powers @ lam + self.toeplitz[: size * self.n, : size * self.m] @ c[a:top].ravel()
            )
            out[a:top] = part.reshape(size, self.n)
            lam = out[a]
            top = a
        return out
