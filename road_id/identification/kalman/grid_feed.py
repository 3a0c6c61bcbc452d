"""The distance-stepped smoother's measurements: the filtered input where the axle meets a cell.

The anti-alias filter runs at the input rate (:class:`~.antialias.Decimator` keeping every
sample). Step k of the distance-stepped filter is the instant the front axle reaches ``k h``
(linear in distance between two input samples); its measurement is the filtered signal there,
read by a cubic Lagrange interpolation through the two samples on each side. The filter's
output is band-limited to a fraction of the input rate, so the cubic is close to exact (about
1e-5 of the signal at 30 Hz from 1 kHz samples); a step whose four samples are not all valid is
a missing measurement. :class:`GridCrossings` works chunk by chunk with the same numbers as on
the whole record.

Inputs that are not decimated (about 200 Hz) are filtered at their own rate, where the
filter's discretisation (exact for an input linear between samples) is measurably off the
analog filter of the model: linear interpolation attenuates a frequency f by
``sinc^2(f T)`` (1.4 % at the wheel hop's 13 Hz from 200 Hz samples). ``emphasis`` a applies
the symmetric FIR ``[-a, 1 + 2a, -a]`` to the samples, whose gain ``1 + a (2 pi f T)^2 + ...``
undoes that to second order for a = 1/12; it is folded into the interpolation (six samples).
"""

from __future__ import annotations

import numpy as np


def _lagrange_weights(tau: np.ndarray) -> np.ndarray:
    """Cubic Lagrange weights (n, 4) at ``tau`` in [0, 1] for samples at -1, 0, 1, 2."""
    t = tau[:, None]
    return np.hstack(
        [
            -t * (t - 1.0) * (t - 2.0) / 6.0,
            (t + 1.0) * (t - 1.0) * (t - 2.0) / 2.0,
            -(t + 1.0) * t * (t - 2.0) / 2.0,
            (t + 1.0) * t * (t - 1.0) / 6.0,
        ]
    )


class GridCrossings:
    """Streaming: input samples' timeline and filtered values in; distance steps out.

    :meth:`timeline` takes each input sample's time (s), front-axle distance (m) and whether
    the speed was known; :meth:`values` the filter's outputs for the same samples, in order
    (possibly later: the gap bridge holds rows back). Both return the steps now complete:
    ``(time_s (k,), values (k, c), valid (k, c), extra_var (k, c) or None)``, step j of the
    record at distance ``j h``.
    """

    def __init__(self, h: float, channels: int, emphasis: float = 0.0) -> None:
        self.h = h
        self._c = channels
        self._emphasis = float(emphasis)
        self._reach = 1 if emphasis else 0  # extra samples read on each side
        self._t = np.zeros(0)
        self._d = np.zeros(0)
        self._ok = np.zeros(0, dtype=bool)
        self._y = np.zeros((0, channels))
        self._valid = np.zeros((0, channels), dtype=bool)
        self._extra = np.zeros((0, channels))
        self._any_extra = False
        self._first = 0  # buffer index of the first pair not yet processed
        self._next_k = 0  # the next grid index to emit

    def timeline(self, time_s: np.ndarray, distance_m: np.ndarray, speed_ok: np.ndarray):
        """Add samples' times, distances and speed flags; return the steps now complete."""
        self._t = np.concatenate([self._t, time_s])
        self._d = np.concatenate([self._d, distance_m])
        self._ok = np.concatenate([self._ok, speed_ok])
        return self._emit(final=False)

    def values(self, values: np.ndarray, valid: np.ndarray, extra: np.ndarray | None):
        """Add filtered rows (n, c), their validity and extra variance; return new steps."""
        self._y = np.vstack([self._y, values])
        self._valid = np.vstack([self._valid, valid])
        if extra is None:
            extra = np.zeros(values.shape)
        else:
            self._any_extra = True
        self._extra = np.vstack([self._extra, extra])
        return self._emit(final=False)

    def flush(self):
        """End of the record: emit the steps of the last pair (its right neighbour repeated)."""
        return self._emit(final=True)

    def _emit(self, final: bool):
        n = min(self._t.size, self._y.shape[0])
        r = self._reach
        last = n - 2 if final else n - 3 - r  # the last pair (s, s + 1) that can be read now
        pairs = np.arange(self._first, last + 1)
        if not pairs.size:
            return None
        h = self.h
        cells = np.floor(self._d[:n] / h + 1e-9).astype(int)  # last grid index reached
        upto = cells[pairs + 1]
        before = np.maximum.accumulate(np.r_[self._next_k - 1, upto])[:-1]
        pair = np.repeat(pairs, np.maximum(0, upto - before))  # k in (cells[s], cells[s+1]]
        k = self._next_k + np.arange(pair.size)
        self._next_k += pair.size
        self._first = last + 1
        out = None
        if pair.size:
            d0, d1 = self._d[pair], self._d[pair + 1]
            span = np.where(d1 > d0, d1 - d0, 1.0)
            tau = np.clip(np.where(d1 > d0, (k * h - d0) / span, 0.0), 0.0, 1.0)
            t0, t1 = self._t[pair], self._t[pair + 1]
            nb = pair[:, None] + np.arange(-1 - r, 3 + r)[None, :]
            inside = (nb >= 0).all(axis=1)  # the record's first pair has no left neighbour
            nb = np.clip(nb, 0, n - 1)  # at the end the last sample stands in for the next
            weights = _lagrange_weights(tau)
            if r:
                a = self._emphasis
                zero = np.zeros((weights.shape[0], 2))
                weights = (1.0 + 2.0 * a) * np.hstack([zero[:, :1], weights, zero[:, :1]]) - a * (
                    np.hstack([weights, zero]) + np.hstack([zero, weights])
                )
            y = np.einsum("kj,kjc->kc", weights, self._y[nb])
            valid = self._valid[nb].all(axis=1) & inside[:, None]
            valid &= (self._ok[pair] & self._ok[pair + 1])[:, None]
            extra = self._extra[nb].max(axis=1) if self._any_extra else None
            out = (t0 + tau * (t1 - t0), y, valid, extra)
        keep = self._first - 1 - r  # rows before the next pair's left neighbours are done
        if keep > 0:
            for name in ("_t", "_d", "_ok", "_y", "_valid", "_extra"):
                setattr(self, name, getattr(self, name)[keep:])
            self._first -= keep
        return out
