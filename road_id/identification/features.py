"""Features for the data-driven identifiers: decimation, sliding windows, normalisation.

Every filter here is a centred (linear-phase) FIR or a trailing window, so the same code run on a
sliding buffer (the ROS node) and on a whole record (offline) gives the same numbers away from the
record's edges, with a fixed latency of ``FeatureConfig.lookahead_s``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import signal

from road_id.errors import ConfigError
from road_id.signals import Measurements

ANTI_ALIAS_TAPS_PER_RATIO = 20


@dataclass(frozen=True)
class FeatureConfig:
    """Window of past and future body accelerations around each estimate time (at ``rate_hz``).

    ``window_s = (-before, +after)``: a centred window estimates the road under the front axle at
    time t from accelerations in ``[t - before, t + after]`` (fixed lag ``after``); a causal window
    has ``after = 0``. Inside the window every ``tap_step``-th sample is a feature.
    """

    rate_hz: float = 200.0
    window_s: tuple[float, float] = (-1.0, 1.0)
    tap_step: int = 2
    use_roll: bool = False

    def __post_init__(self) -> None:
        # A model file carries these: a forged one must fail here, not as a ZeroDivisionError.
        if not (np.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise ConfigError(f"features: rate_hz must be a finite number > 0, got {self.rate_hz}")
        w = self.window_s
        if len(w) != 2 or not all(np.isfinite(w)) or w[0] > w[1]:
            raise ConfigError(f"features: window_s must be (before <= after) in s, got {w}")
        step = self.tap_step
        if isinstance(step, bool) or int(step) != step or step < 1:
            raise ConfigError(f"features: tap_step must be an integer >= 1, got {self.tap_step}")

    @property
    def offsets(self) -> np.ndarray:
        """Sample offsets (at rate_hz) of the window taps."""
        lo = int(round(self.window_s[0] * self.rate_hz))
        hi = int(round(self.window_s[1] * self.rate_hz))
        return np.arange(lo, hi + 1, self.tap_step)

    @property
    def channels(self) -> list[int]:
        """Columns of ``Measurements.body_acc`` used: z5'', (z6''), z7''."""
        return [0, 1, 2] if self.use_roll else [0, 2]

    @property
    def n_features(self) -> int:
        """Number of features per sample: window taps times channels."""
        return self.offsets.size * len(self.channels)

    def lookahead_s(self, input_rate_hz: float) -> float:
        """Return how far (s) past an estimate's time the inputs must reach.

        The window's future part plus the anti-alias filter's half length.
        """
        return max(self.window_s[1], 0.0) + anti_alias_half_length_s(input_rate_hz, self.rate_hz)


def anti_alias_half_length_s(input_rate_hz: float, output_rate_hz: float) -> float:
    """Return the half length (s) of the anti-alias FIR from ``input_rate_hz`` down (0 if none)."""
    ratio = decimation_ratio(input_rate_hz, output_rate_hz)
    return (ANTI_ALIAS_TAPS_PER_RATIO * ratio // 2) / input_rate_hz if ratio > 1 else 0.0


def decimation_ratio(input_rate_hz: float, output_rate_hz: float) -> int:
    """Return the integer ratio of the two rates; raise ValueError if it is not an integer."""
    ratio = input_rate_hz / output_rate_hz
    r = int(round(ratio))
    if r < 1 or abs(ratio - r) > 1e-3 * ratio:
        raise ValueError(
            f"input rate {input_rate_hz:g} Hz is not an integer multiple of the "
            f"identifier rate {output_rate_hz:g} Hz; build Measurements with "
            "road_id.signals (it resamples)"
        )
    return r


@dataclass
class Decimated:
    """Measurements at the identifier rate.

    ``valid`` is False where any contributing sample was bad.
    """

    time_s: np.ndarray
    speed_mps: np.ndarray
    acc: np.ndarray  # (n, 3) [z5'', z6'', z7'']
    valid: np.ndarray


def decimate(m: Measurements, rate_hz: float) -> Decimated:
    """Anti-alias (centred windowed-sinc FIR) and keep every r-th sample.

    Bad samples are bridged for the filter and flagged: outputs whose filter support touches a bad
    sample are invalid.
    """
    r = decimation_ratio(m.rate_hz, rate_hz)
    acc = m.body_acc.copy()
    valid = m.valid.copy()
    for j in range(3):
        col = acc[:, j]
        ok = np.isfinite(col) & valid
        if ok.any() and not ok.all():
            acc[:, j] = np.interp(np.arange(col.size), np.flatnonzero(ok), col[ok])
        elif not ok.any():
            acc[:, j] = 0.0
    if r == 1:
        return Decimated(m.time_s.copy(), m.speed_mps.copy(), acc, valid)
    taps = signal.firwin(ANTI_ALIAS_TAPS_PER_RATIO * r + 1, 0.8 / r)
    filtered = signal.oaconvolve(acc, taps[:, None], mode="same", axes=0)
    bad = signal.oaconvolve((~valid).astype(float), np.ones(taps.size), mode="same") > 0.5
    # Align decimated samples to absolute sample indices so chunked and whole-record runs coincide.
    keep = slice(0, None, r)
    return Decimated(m.time_s[keep], m.speed_mps[keep], filtered[keep], ~bad[keep])


def window_valid(
    valid: np.ndarray, config: FeatureConfig, rows: np.ndarray | None = None
) -> np.ndarray:
    """Rows whose whole window span lies inside the record and holds only valid samples."""
    offsets = config.offsets
    n = valid.size
    rows = np.arange(n) if rows is None else rows
    bad = np.concatenate([[0], np.cumsum(~valid)])
    lo, hi = rows + offsets[0], rows + offsets[-1]
    inside = (lo >= 0) & (hi < n)
    lo_c, hi_c = np.clip(lo, 0, n), np.clip(hi + 1, 0, n)
    return inside & (bad[hi_c] - bad[lo_c] == 0)


def window_matrix(
    acc: np.ndarray, valid: np.ndarray, config: FeatureConfig, rows: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Return window features and a mask of rows whose window is complete and valid.

    Features are (len(rows), n_features) float32.

    Feature order: channel-major (all taps of z5'', then z6'' if used, then z7'').
    """
    offsets = config.offsets
    n = acc.shape[0]
    rows = np.arange(n) if rows is None else rows
    idx_c = np.clip(rows[:, None] + offsets[None, :], 0, n - 1)
    feats = np.concatenate([acc[idx_c, c].astype(np.float32) for c in config.channels], axis=1)
    return feats, window_valid(valid, config, rows)


def apply_window_filter(acc: np.ndarray, weights: np.ndarray, config: FeatureConfig) -> np.ndarray:
    """Output of a linear window filter ``weights`` (n_features, k) at every sample: (n, k).

    Equivalent to ``window_matrix(acc) @ weights`` but done as FIR correlations (no big matrix).
    Rows whose window leaves the record are computed with zero padding; callers mask them.
    """
    offsets = config.offsets
    n_taps = offsets.size
    n = acc.shape[0]
    out = np.zeros((n, weights.shape[1]))
    # Upsample the tap weights onto every sample offset, then correlate each channel.
    span = np.arange(offsets[0], offsets[-1] + 1)
    for ci, c in enumerate(config.channels):
        kernel = np.zeros((span.size, weights.shape[1]))
        kernel[offsets - offsets[0]] = weights[ci * n_taps : (ci + 1) * n_taps]
        # y[t] = sum_k w[k] x[t + off_k]: a correlation, i.e. convolution with the reversed kernel.
        full = signal.oaconvolve(acc[:, c][:, None], kernel[::-1], mode="full", axes=0)
        start = span.size - 1 + offsets[0]
        out += _shifted(full, start, n)
    return out


def _shifted(full: np.ndarray, start: int, n: int) -> np.ndarray:
    res = np.zeros((n, full.shape[1]))
    lo, hi = max(0, start), min(full.shape[0], start + n)
    if hi > lo:
        res[lo - start : hi - start] = full[lo:hi]
    return res


def trailing_rms(x: np.ndarray, valid: np.ndarray, n_window: int, floor: float) -> np.ndarray:
    """Return the RMS over the last ``n_window`` valid samples, at least ``floor``.

    The window expands from the start of the record.
    """
    sq = np.where(valid, x, 0.0) ** 2
    csum = np.concatenate([[0.0], np.cumsum(sq)])
    ccount = np.concatenate([[0], np.cumsum(valid.astype(int))])
    i = np.arange(1, x.size + 1)
    j = np.maximum(0, i - n_window)
    count = np.maximum(ccount[i] - ccount[j], 1)
    return np.maximum(np.sqrt((csum[i] - csum[j]) / count), floor)
