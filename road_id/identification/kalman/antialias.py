"""Anti-alias low-pass and decimation of the estimator's input, and exact discretisation.

The analog Butterworth of :func:`antialias_analog` is both applied to the input (by
:class:`Decimator`, discretised exactly at the input step) and modelled as states in the
estimator, so the decimated samples are modelled exactly (see ``docs/identifiers/kalman.md``).
"""

from __future__ import annotations

import numpy as np
from scipy import linalg, signal

from road_id.identification.kalman.config import AA_ORDER


def antialias_analog(
    cutoff_hz: float, order: int = AA_ORDER
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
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
    aug[:n, n : n + m] = B
    aug[n : n + m, n + m :] = np.eye(m)
    E = linalg.expm(aug * dt)
    return E[:n, :n], E[:n, n : n + m], E[:n, n + m :]


class Decimator:
    """Streaming anti-alias low-pass + decimation by ``factor``, with a missing-sample mask.

    The low-pass is :func:`antialias_analog` discretised exactly at the input step for an input
    linear between samples. Output j is the filter output at input sample ``j * factor``. A
    non-finite input is replaced by the last finite one, and the outputs of the next ``settle``
    input samples (and of the first ones, while the filter starts from rest) are marked invalid.
    ``cutoff_hz`` None: no filter, each sample is its own output (``factor`` must be 1).
    ``every``: keep every that many filtered samples instead (1: all of them, for
    :mod:`.grid_feed`).
    """

    def __init__(
        self,
        factor: int,
        dt_in_s: float,
        cutoff_hz: float | None,
        channels: int,
        every: int = 0,
    ) -> None:
        if cutoff_hz is None and factor > 1:
            raise ValueError("decimation needs the anti-alias filter's cut-off")
        self.factor = factor
        self.every = every or factor
        self._channels = channels
        if cutoff_hz is not None:
            A, B, C = antialias_analog(cutoff_hz)
            Phi, G0, G1 = foh(A, B[:, None], dt_in_s)
            Bd1 = G1[:, 0] / dt_in_s
            # z+ = Phi z + (G0 - Bd1) u + Bd1 u+; with xi = z - Bd1 u:
            # xi+ = Phi xi + (Phi Bd1 + G0 - Bd1) u, output C z = C xi + C Bd1 u.
            b, a = signal.ss2tf(
                Phi, (Phi @ Bd1 + G0[:, 0] - Bd1)[:, None], C[None, :], np.array([[C @ Bd1]])
            )
            self.sos = signal.tf2sos(b[0], a)
            impulse = signal.sosfilt(self.sos, np.r_[1.0, np.zeros(int(2.0 / dt_in_s))])
            envelope = np.abs(impulse) / np.max(np.abs(impulse))
            # Input samples it takes to forget a disturbance.
            self.settle = int(np.flatnonzero(envelope > 1e-3)[-1]) + 1
            self._zi = np.zeros((self.sos.shape[0], 2, channels))
            # How a bridged sample's error variance reaches the outputs (an FIR of h^2).
            self._h2 = impulse[: self.settle] ** 2
            self._wzi = np.zeros((self._h2.size - 1, channels))
        else:
            self.sos, self.settle, self._zi = None, 1, None
            self._h2, self._wzi = np.ones(1), np.zeros((0, channels))
        self._since_bad = np.zeros(channels, dtype=int)  # input samples since the last bad one
        self._last = np.zeros(channels)
        self._n = 0

    def push(
        self, values: np.ndarray, fill_var: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
        """Filter input rows (n, c).

        Returns (output step numbers, values (m, c), valid (m, c), extra variance (m, c) or None).

        ``fill_var`` (n, c): the error variance of input samples that were bridged (0 for a
        measured one); each output gets the sum of what its filter window holds of it, the
        error variance it carries from them (the errors of one bridged sample in neighbouring
        outputs are correlated; that is ignored).
        """
        n_in = values.shape[0]
        idx = np.arange(n_in)
        bad = ~np.isfinite(values)
        held = values.copy()
        since = np.empty((n_in, self._channels), dtype=int)
        for j in range(self._channels):
            last_good = np.maximum.accumulate(np.where(~bad[:, j], idx, -1))
            held[:, j] = np.where(
                last_good >= 0, values[np.maximum(last_good, 0), j], self._last[j]
            )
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
        keep = index % self.every == 0
        self._n += n_in
        extra = None
        if fill_var is not None and (np.any(fill_var) or np.any(self._wzi)):
            if self._wzi.size:
                spread, self._wzi = signal.lfilter(self._h2, [1.0], fill_var, axis=0, zi=self._wzi)
            else:
                spread = fill_var
            extra = spread[keep]
        return index[keep] // self.every, filtered[keep], since[keep] >= self.settle, extra


def interpolation_error_var(values: np.ndarray, max_run: int) -> np.ndarray:
    """Variance (max_run, c) of linear interpolation across a run of 1..max_run missing samples.

    Read from the data itself: each run length g is bridged between samples ``g + 1`` apart
    wherever all of them are finite, and the error against the samples in between is taken at
    its worst position. It holds the signal's curvature and the noise of the three samples;
    inf where there are too few samples.
    """
    x = np.asarray(values, dtype=float)
    x = np.where(np.isfinite(x), x, np.nan)
    n, c = x.shape
    out = np.full((max_run, c), np.inf)
    for g in range(1, max_run + 1):
        if n < g + 2 + 64:
            break
        left, right = x[: n - g - 1], x[g + 1 :]
        worst = np.zeros(c)
        for i in range(1, g + 1):
            error = left + (right - left) * (i / (g + 1)) - x[i : n - g - 1 + i]
            ok = np.isfinite(error)
            for j in range(c):
                if ok[:, j].sum() >= 64:
                    worst[j] = max(worst[j], float(np.mean(error[ok[:, j], j] ** 2)))
                else:
                    worst[j] = np.inf
        out[g - 1] = worst
    return out


class GapBridge:
    """Streaming linear interpolation across short runs of missing samples, per channel.

    A run of at most ``max_run`` non-finite samples with finite samples on both sides is filled
    by the straight line between them; longer runs, and runs at the start of the record, stay
    non-finite. Rows are released once every channel's runs are resolved (the sample after a
    short run is needed), so the output lags the input by up to ``max_run`` samples;
    :meth:`flush` releases the rest at the end of a record. The error variance of a fill
    (:func:`interpolation_error_var`) is read from the record's first ``stat_samples`` rows,
    which are held until then, so any chunking of the record gives the same result.
    """

    def __init__(self, max_run: int, channels: int, stat_samples: int) -> None:
        self.max_run = max_run
        self.stat_samples = stat_samples
        self.error_var: np.ndarray | None = None  # (max_run, channels) once known
        self._buf = np.zeros((0, channels))
        self._last = np.full(channels, np.nan)  # last released finite value per channel
        self._run_before = np.zeros(channels, int)  # released non-finite samples at the end
        self.n_bridged = 0  # input rows with a filled channel so far

    def push(self, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Input rows (n, c) in; returns the released rows (m, c) and their fill variance."""
        buf = np.vstack([self._buf, np.asarray(values, dtype=float)])
        if self.error_var is None:
            if buf.shape[0] < self.stat_samples:
                self._buf = buf
                return self._release(buf, 0)
            self.error_var = interpolation_error_var(buf[: self.stat_samples], self.max_run)
        n = release = buf.shape[0]
        for j in range(buf.shape[1]):
            good = np.flatnonzero(np.isfinite(buf[:, j]))
            if good.size:  # a short trailing run waits for the sample after it
                if 0 < n - (good[-1] + 1) <= self.max_run:
                    release = min(release, int(good[-1]) + 1)
            elif 0 < n and self._run_before[j] + n <= self.max_run:
                release = 0
        return self._release(buf, release)

    def flush(self) -> tuple[np.ndarray, np.ndarray]:
        """Release everything held (a trailing short run stays non-finite)."""
        if self.error_var is None:
            self.error_var = interpolation_error_var(self._buf, self.max_run)
        return self._release(self._buf, self._buf.shape[0])

    def _release(self, buf: np.ndarray, count: int) -> tuple[np.ndarray, np.ndarray]:
        rows, self._buf = buf[:count].copy(), buf[count:]
        var = np.zeros(rows.shape)
        filled = np.zeros(rows.shape, dtype=bool)
        for j in range(rows.shape[1]):
            x = rows[:, j]
            bad = ~np.isfinite(x)
            if bad.any():
                # Runs of bad samples [a, b); a run at row 0 continues the released one.
                edges = np.diff(np.concatenate([[0], bad.astype(int), [0]]))
                for a, b in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)):
                    left = self._last[j] if a == 0 else x[a - 1]
                    g = b - a
                    if (
                        b < x.size
                        and (a > 0 or self._run_before[j] == 0)
                        and g <= self.max_run
                        and np.isfinite(left)
                        and np.isfinite(self.error_var[g - 1, j])
                    ):
                        x[a:b] = left + (x[b] - left) * np.arange(1, g + 1) / (g + 1)
                        var[a:b, j] = self.error_var[g - 1, j]
                        filled[a:b, j] = True
                bad = ~np.isfinite(x)
            if x.size:
                last_good = np.flatnonzero(~bad)
                self._run_before[j] = (
                    x.size - (last_good[-1] + 1)
                    if last_good.size
                    else self._run_before[j] + x.size
                )
                if last_good.size:
                    self._last[j] = x[last_good[-1]]
        self.n_bridged += int(np.count_nonzero(filled.any(axis=1)))
        return rows, var
