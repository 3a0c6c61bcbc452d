"""Anti-alias low-pass and decimation of the estimator's input, and exact discretisation.

The analog Butterworth of :func:`antialias_analog` is both applied to the input (by
:class:`Decimator`, discretised exactly at the input step) and modelled as states in the
estimator, so the decimated samples are modelled exactly (see ``docs/identifiers/kalman.md``).
"""
from __future__ import annotations

import numpy as np
from scipy import linalg, signal

from road_id.identification.kalman.config import AA_ORDER


def antialias_analog(cutoff_hz: float,
                     order: int = AA_ORDER) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Analog Butterworth low-pass of one channel as a state space (A, B, C), unit DC gain.

    A cascade of second-order sections, each with states ``(p, v)``:
    ``p' = w v``, ``v' = w (u - p) - 2 zeta w v`` (p follows the section's input u at DC, v is a
    scaled rate), so all states have the signal's own scale (well conditioned next to the car).
    """
    if order % 2:
        raise ValueError("anti-alias order must be even")
    w = 2.0 * np.pi * cutoff_hz
    n = order
    A = np.zeros((n, n))
    B = np.zeros(n)
    B[1] = w
    for i in range(n // 2):
        zeta = np.sin(np.pi * (2 * i + 1) / (2 * n))  # Butterworth pole damping ratios
        p, v = 2 * i, 2 * i + 1
        A[p, v] = w
        A[v, p] = -w
        A[v, v] = -2.0 * zeta * w
        if i > 0:
            A[v, 2 * i - 2] = w  # input of this section: p of the previous one
    C = np.zeros(n)
    C[n - 2] = 1.0
    return A, B, C


def foh(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact first-order-hold discretisation of x' = A x + B u over ``dt`` (s).

    Returns (Phi, G0, G1) with x+ = Phi x + G0 u + G1 (u+ - u) / dt.
    """
    n, m = A.shape[0], B.shape[1]
    aug = np.zeros((n + 2 * m, n + 2 * m))
    aug[:n, :n] = A
    aug[:n, n:n + m] = B
    aug[n:n + m, n + m:] = np.eye(m)
    E = linalg.expm(aug * dt)
    return E[:n, :n], E[:n, n:n + m], E[:n, n + m:]


class Decimator:
    """Streaming anti-alias low-pass + decimation by ``factor``, with a missing-sample mask.

    The low-pass is :func:`antialias_analog` discretised exactly at the input step for an input
    linear between samples. Output j is the filter output at input sample ``j * factor``. A
    non-finite input is replaced by the last finite one, and the outputs of the next ``settle``
    input samples (and of the first ones, while the filter starts from rest) are marked invalid.
    ``factor == 1``: no filter, each sample is its own output.
    """

    def __init__(self, factor: int, dt_in_s: float, cutoff_hz: float, channels: int) -> None:
        self.factor = factor
        self._channels = channels
        if factor > 1:
            A, B, C = antialias_analog(cutoff_hz)
            Phi, G0, G1 = foh(A, B[:, None], dt_in_s)
            Bd1 = G1[:, 0] / dt_in_s
            # z+ = Phi z + (G0 - Bd1) u + Bd1 u+; with xi = z - Bd1 u:
            # xi+ = Phi xi + (Phi Bd1 + G0 - Bd1) u, output C z = C xi + C Bd1 u.
            b, a = signal.ss2tf(Phi, (Phi @ Bd1 + G0[:, 0] - Bd1)[:, None], C[None, :],
                                np.array([[C @ Bd1]]))
            self.sos = signal.tf2sos(b[0], a)
            impulse = signal.sosfilt(self.sos, np.r_[1.0, np.zeros(int(2.0 / dt_in_s))])
            envelope = np.abs(impulse) / np.max(np.abs(impulse))
            # Input samples it takes to forget a disturbance.
            self.settle = int(np.flatnonzero(envelope > 1e-3)[-1]) + 1
            self._zi = np.zeros((self.sos.shape[0], 2, channels))
        else:
            self.sos, self.settle, self._zi = None, 1, None
        self._since_bad = np.zeros(channels, dtype=int)  # input samples since the last bad one
        self._last = np.zeros(channels)
        self._n = 0

    def push(self, values: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Filter input rows (n, c); returns (output step numbers, values (m, c), valid (m, c))."""
        n_in = values.shape[0]
        idx = np.arange(n_in)
        bad = ~np.isfinite(values)
        held = values.copy()
        since = np.empty((n_in, self._channels), dtype=int)
        for j in range(self._channels):
            last_good = np.maximum.accumulate(np.where(~bad[:, j], idx, -1))
            held[:, j] = np.where(last_good >= 0, values[np.maximum(last_good, 0), j],
                                  self._last[j])
            last_bad = np.maximum.accumulate(np.where(bad[:, j], idx, -1))
            since[:, j] = np.where(last_bad >= 0, idx - last_bad, self._since_bad[j] + idx + 1)
        if self.sos is not None:
            filtered, self._zi = signal.sosfilt(self.sos, held, axis=0, zi=self._zi)
        else:
            filtered = held
        if n_in:
            self._last = held[-1].copy()
            self._since_bad = since[-1].copy()
        index = self._n + idx
        keep = index % self.factor == 0
        self._n += n_in
        return index[keep] // self.factor, filtered[keep], since[keep] >= self.settle
