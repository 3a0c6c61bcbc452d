"""Irregular sensor streams onto the identifiers' uniform time grid, offline and streaming.

A real IMU delivers samples at whatever rate its driver chose, with jittered stamps and dropped
samples. :func:`resample` puts such a stream on the uniform grid ``t0 + k / rate_hz`` (``t0`` the
first stamp) by a normalised windowed-sinc convolution evaluated at each grid time ``T``::

    y(T) = sum_i w_i x_i / sum_i w_i,    w_i = h(T - t_i) dt_i

``h`` is a Kaiser-windowed sinc low-pass (the anti-alias filter: cutoff ``ANTI_ALIAS_FRACTION``
of the lower of the input and grid Nyquist frequencies, ``KERNEL_ZEROS`` zero crossings each
side, so the passband is flat to 1e-3 up to 0.32 of the lower rate) and ``dt_i`` the trapezoidal
weight of stamp i (half the distance between its neighbours). That is the convolution integral of
the filter done by quadrature on the true sample times: jitter is taken as it comes, a dropped
sample is bridged by the trapezoid over its neighbours, and the normalisation keeps a constant
(gravity in the specific force) exact.

Gaps: an interval of more than ``GAP_FACTOR`` nominal periods misses ``round(dt / period) - 1``
samples. Up to ``MAX_BRIDGED_SAMPLES`` of them are bridged and counted; a longer gap masks every
grid point whose kernel support reaches into it (no road is invented there), as do an invalid
(non-finite) sample in the support and a support that leaves the record. Stamps that go
backwards, and inputs slower than ``MIN_INPUT_RATE_HZ``, are a :class:`~road_id.errors.UserError`.

:class:`StreamingResampler` computes the same numbers chunk by chunk: a grid point is emitted
once a stamp beyond its support has arrived (latency: the kernel half-width).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import special

from road_id.errors import UserError

MIN_INPUT_RATE_HZ = 50.0
GRID_BASE_HZ = 200.0          # the learned identifiers run at 200 Hz: grids are multiples of it
ANTI_ALIAS_FRACTION = 0.8     # cutoff as a fraction of the lower Nyquist frequency
KERNEL_ZEROS = 12             # zero crossings of the sinc on each side
KAISER_BETA = 8.0
GAP_FACTOR = 1.5              # an interval longer than this many periods has missing samples
MAX_BRIDGED_SAMPLES = 4       # missing samples bridged per gap; more mask and reset
_BLOCK = 4096                 # grid points per vectorised block (bounds memory)


def grid_rate_hz(input_rate_hz: float, base_hz: float = GRID_BASE_HZ) -> float:
    """The uniform grid for an input rate: the nearest integer multiple of ``base_hz`` (>= base)."""
    return base_hz * max(1, int(round(input_rate_hz / base_hz)))


@dataclass(frozen=True)
class Kernel:
    """Kaiser-windowed sinc low-pass with unit area; ``half_width_s`` is its support (s)."""

    cutoff_hz: float
    half_width_s: float

    @classmethod
    def for_rates(cls, input_rate_hz: float, grid_rate_hz: float) -> "Kernel":
        cutoff = ANTI_ALIAS_FRACTION * 0.5 * min(input_rate_hz, grid_rate_hz)
        return cls(cutoff_hz=cutoff, half_width_s=KERNEL_ZEROS / (2.0 * cutoff))

    def __call__(self, tau_s: np.ndarray) -> np.ndarray:
        x = np.clip(np.abs(tau_s) / self.half_width_s, 0.0, 1.0)
        window = special.i0(KAISER_BETA * np.sqrt(1.0 - x * x)) / special.i0(KAISER_BETA)
        window[np.abs(tau_s) > self.half_width_s] = 0.0
        return 2.0 * self.cutoff_hz * np.sinc(2.0 * self.cutoff_hz * tau_s) * window


@dataclass
class GapReport:
    """What the resampler did about missing samples. Times are stamps (s)."""

    bridged_gaps: int = 0
    bridged_samples: int = 0        # missing samples bridged inside short gaps
    long_gaps: list[tuple[float, float]] = field(default_factory=list)  # (last stamp before, first after)
    dropped_stamps: int = 0         # samples without a finite stamp (left out)
    invalid_samples: int = 0        # stamped samples with a non-finite or invalid value (masked)

    def merge(self, other: "GapReport") -> None:
        self.bridged_gaps += other.bridged_gaps
        self.bridged_samples += other.bridged_samples
        self.long_gaps += other.long_gaps
        self.dropped_stamps += other.dropped_stamps
        self.invalid_samples += other.invalid_samples

    def warnings(self, what: str = "input") -> list[str]:
        """Human-readable lines for the CLI and diagnostics (empty when nothing happened)."""
        out = []
        if self.dropped_stamps:
            out.append(f"{self.dropped_stamps} {what} sample(s) without a finite time stamp were left out")
        if self.bridged_gaps:
            out.append(f"{self.bridged_samples} missing {what} sample(s) in {self.bridged_gaps} short gap(s) "
                       f"were bridged")
        for a, b in self.long_gaps:
            out.append(f"{what} gap of {b - a:.3f} s from t = {a:.3f} s: no estimate across it")
        return out


@dataclass
class Resampled:
    """Samples on the uniform grid; ``valid`` is False where no trustworthy value exists."""

    time_s: np.ndarray
    values: np.ndarray        # (m, k) kernel-resampled channels
    held: np.ndarray          # (m, j) linearly interpolated channels (e.g. speed)
    valid: np.ndarray
    rate_hz: float
    input_rate_hz: float
    gaps: GapReport


def check_stamps(time_s: np.ndarray, what: str = "input") -> None:
    """Finite stamps must increase strictly; at least two are needed."""
    if time_s.size < 2:
        raise UserError(f"{what}: need at least two samples with a time stamp")
    dt = np.diff(time_s)
    back = np.flatnonzero(dt <= 0)
    if back.size:
        i = int(back[0]) + 1
        raise UserError(f"{what}: time stamps go backwards or repeat at {back.size} sample(s), first at sample "
                        f"{i} (t = {time_s[i]:.6f} s after {time_s[i - 1]:.6f} s); sort or fix the stamps")


def _check_increasing(time_s: np.ndarray, what: str) -> None:
    back = np.flatnonzero(np.diff(time_s) <= 0)
    if back.size:
        i = int(back[0]) + 1
        raise UserError(f"{what}: time stamps go backwards or repeat (t = {time_s[i]:.6f} s after "
                        f"{time_s[i - 1]:.6f} s); sort or fix the stamps")


def nominal_period_s(time_s: np.ndarray, input_rate_hz: float | None = None, what: str = "input") -> float:
    """The nominal sample period: ``1 / input_rate_hz`` when given, else the median stamp interval.

    Raises a UserError below ``MIN_INPUT_RATE_HZ``.
    """
    period = 1.0 / input_rate_hz if input_rate_hz else float(np.median(np.diff(time_s)))
    if not np.isfinite(period) or 1.0 / period < MIN_INPUT_RATE_HZ:
        raise UserError(f"{what}: sample rate {1.0 / period:.1f} Hz is below the {MIN_INPUT_RATE_HZ:g} Hz the "
                        "identifiers need")
    return period


def _gap_intervals(time_s: np.ndarray, period: float) -> tuple[np.ndarray, GapReport]:
    """Indices i of long gaps (between stamps i and i + 1) and the report of all gaps."""
    dt = np.diff(time_s)
    missing = np.where(dt > GAP_FACTOR * period, np.rint(dt / period).astype(int) - 1, 0)
    missing = np.maximum(missing, 0)
    long = missing > MAX_BRIDGED_SAMPLES
    short = (missing > 0) & ~long
    idx = np.flatnonzero(long)
    report = GapReport(bridged_gaps=int(short.sum()), bridged_samples=int(missing[short].sum()),
                       long_gaps=[(float(time_s[i]), float(time_s[i + 1])) for i in idx])
    return idx, report


def _bridge(t: np.ndarray, x: np.ndarray, ok: np.ndarray, hv: np.ndarray, period: float
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Insert the missing samples of short gaps on the nominal lattice of their interval.

    Values: the cubic through the two stamps each side (linear where a side has only one), valid
    when both edge samples are; held channels linear. A pure function of the samples, so a
    streaming buffer that holds the neighbours bridges exactly as the whole record does.
    """
    dt = np.diff(t)
    missing = np.where(dt > GAP_FACTOR * period, np.rint(dt / period).astype(int) - 1, 0)
    gaps = np.flatnonzero((missing > 0) & (missing <= MAX_BRIDGED_SAMPLES))
    if gaps.size == 0:
        return t, x, ok, hv
    m = missing[gaps]
    gap_of = np.repeat(gaps, m)
    k = np.concatenate([np.arange(1, mi + 1) for mi in m])
    frac = k / np.repeat(m + 1, m)
    tn = t[gap_of] + frac * dt[gap_of]
    n = t.size
    nodes = np.clip(gap_of[:, None] + np.array([-1, 0, 1, 2])[None, :], 0, n - 1)
    cubic = (gap_of >= 1) & (gap_of + 2 < n) & np.all(ok[nodes], axis=1)
    xn = x[gap_of] + (x[gap_of + 1] - x[gap_of]) * frac[:, None]
    if cubic.any():
        tc, nd = tn[cubic], nodes[cubic]
        tt = t[nd]
        lag = np.ones((tc.size, 4))
        for a in range(4):
            for b in range(4):
                if a != b:
                    lag[:, a] *= (tc - tt[:, b]) / (tt[:, a] - tt[:, b])
        xn[cubic] = np.einsum("ma,mac->mc", lag, x[nd])
    hn = hv[gap_of] + (hv[gap_of + 1] - hv[gap_of]) * frac[:, None]
    okn = ok[gap_of] & ok[gap_of + 1]
    at = np.repeat(gaps + 1, m)  # insert before the stamp after each gap
    return (np.insert(t, at, tn), np.insert(x, at, xn, axis=0), np.insert(ok, at, okn),
            np.insert(hv, at, hn, axis=0))


def _weights(time_s: np.ndarray, period: float, long_idx: np.ndarray) -> np.ndarray:
    """Trapezoidal weight of each stamp; a long gap (or the record's ends) counts as one period."""
    h = np.diff(time_s)
    h[long_idx] = period
    h = np.concatenate([[period], h, [period]])
    return 0.5 * (h[:-1] + h[1:])


def _evaluate(t: np.ndarray, x: np.ndarray, ok: np.ndarray, dt_w: np.ndarray, held: np.ndarray,
              grid: np.ndarray, kernel: Kernel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Kernel channels, linearly interpolated channels and the count of bad samples in each support."""
    w_half = kernel.half_width_s
    values = np.zeros((grid.size, x.shape[1]))
    bad_before = np.concatenate([[0], np.cumsum(~ok)])
    lo_all = np.searchsorted(t, grid - w_half, side="left")
    hi_all = np.searchsorted(t, grid + w_half, side="right")
    xs = np.where(ok[:, None], x, 0.0)
    for start in range(0, grid.size, _BLOCK):
        sl = slice(start, start + _BLOCK)
        lo, hi, g = lo_all[sl], hi_all[sl], grid[sl]
        if g.size == 0:
            continue
        k = max(1, int(np.max(hi - lo)))
        idx = lo[:, None] + np.arange(k)[None, :]
        inside = idx < hi[:, None]
        idx = np.minimum(idx, t.size - 1)
        w = kernel(g[:, None] - t[idx]) * dt_w[idx] * (inside & ok[idx])
        total = w.sum(axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            values[sl] = np.einsum("mk,mkc->mc", w, xs[idx]) / total[:, None]
        values[sl][~(np.abs(total) > 0)] = 0.0
    bad = bad_before[hi_all] - bad_before[lo_all]
    held_out = np.column_stack([np.interp(grid, t, held[:, j]) for j in range(held.shape[1])]) \
        if held.shape[1] else np.empty((grid.size, 0))
    return values, held_out, bad


def _long_gap_mask(grid: np.ndarray, gaps: list[tuple[float, float]], w_half: float) -> np.ndarray:
    """Grid points whose support reaches into a long gap."""
    hit = np.zeros(grid.size, dtype=bool)
    for a, b in gaps:
        hit |= (grid + w_half > a) & (grid - w_half < b)
    return hit


def resample(time_s: np.ndarray, values: np.ndarray, *, held: np.ndarray | None = None,
             valid: np.ndarray | None = None, rate_hz: float | None = None,
             input_rate_hz: float | None = None, what: str = "input") -> Resampled:
    """Resample a whole record onto ``t0 + k / rate_hz`` (default :func:`grid_rate_hz` of the input).

    ``values`` (n, k) go through the anti-alias kernel; ``held`` (n, j) channels (speed) are
    interpolated linearly. ``valid`` marks good input samples (non-finite values are bad anyway);
    ``input_rate_hz`` is the nominal rate (default: from the median stamp interval).
    """
    t = np.asarray(time_s, dtype=float).ravel()
    x = np.asarray(values, dtype=float).reshape(t.size, -1)
    hv = np.empty((t.size, 0)) if held is None else np.asarray(held, dtype=float).reshape(t.size, -1)
    ok = np.all(np.isfinite(x), axis=1)
    if valid is not None:
        ok &= np.asarray(valid, dtype=bool)
    stamped = np.isfinite(t)
    dropped = int((~stamped).sum())
    t, x, hv, ok = t[stamped], x[stamped], hv[stamped], ok[stamped]
    check_stamps(t, what)
    period = nominal_period_s(t, input_rate_hz, what)
    f_out = float(rate_hz) if rate_hz else grid_rate_hz(1.0 / period)
    kernel = Kernel.for_rates(1.0 / period, f_out)
    _, report = _gap_intervals(t, period)
    report.dropped_stamps = dropped
    report.invalid_samples = int((~ok).sum())
    hv = np.where(np.isfinite(hv), hv, 0.0)
    t_end = t[-2]  # a stamp beyond the support, and one more for the bridging cubic (as when streaming)
    grid = t[0] + np.arange(int(np.floor((t[-1] - t[0]) * f_out + 1e-9)) + 1) / f_out
    t, x, ok, hv = _bridge(t, np.where(np.isfinite(x), x, 0.0), ok, hv, period)
    long_idx, _ = _gap_intervals(t, period)
    y, h, bad = _evaluate(t, x, ok, _weights(t, period, long_idx), hv, grid, kernel)
    w = kernel.half_width_s
    good = (bad == 0) & (grid - w > t[0]) & (grid + w < t_end) & ~_long_gap_mask(grid, report.long_gaps, w)
    return Resampled(time_s=grid, values=y, held=h, valid=good, rate_hz=f_out, input_rate_hz=1.0 / period,
                     gaps=report)


class StreamingResampler:
    """:func:`resample` chunk by chunk: the same grid and the same numbers, for a live stream.

    The nominal input rate must be known (the node's ``input_rate_hz``) so that the grid, the
    kernel and the gap classification do not depend on how much of the stream has been seen.
    """

    def __init__(self, input_rate_hz: float, n_values: int, n_held: int = 0, rate_hz: float | None = None,
                 what: str = "input") -> None:
        self.period = nominal_period_s(np.array([0.0, 1.0 / input_rate_hz]), input_rate_hz, what)
        self.input_rate_hz = float(input_rate_hz)
        self.rate_hz = float(rate_hz) if rate_hz else grid_rate_hz(self.input_rate_hz)
        self.kernel = Kernel.for_rates(self.input_rate_hz, self.rate_hz)
        self.what = what
        self._k, self._j = n_values, n_held
        self.gaps = GapReport()
        self.reset()

    def reset(self) -> None:
        """Start a new grid at the next stamp (after a reset of the consumer)."""
        self._t = np.empty(0)
        self._x = np.empty((0, self._k))
        self._h = np.empty((0, self._j))
        self._ok = np.empty(0, dtype=bool)
        self._t0: float | None = None
        self._next_k = 0
        self._long: list[tuple[float, float]] = []

    @property
    def latency_s(self) -> float:
        """How long after a grid time its value is emitted, at least (the kernel half-width)."""
        return self.kernel.half_width_s

    def push(self, time_s: np.ndarray, values: np.ndarray, held: np.ndarray | None = None,
             valid: np.ndarray | None = None) -> Resampled:
        """Add samples; returns the grid points that became final (possibly none)."""
        t = np.asarray(time_s, dtype=float).ravel()
        x = np.asarray(values, dtype=float).reshape(t.size, self._k)
        hv = np.empty((t.size, 0)) if held is None else np.asarray(held, dtype=float).reshape(t.size, self._j)
        ok = np.all(np.isfinite(x), axis=1)
        if valid is not None:
            ok &= np.asarray(valid, dtype=bool)
        stamped = np.isfinite(t)
        self.gaps.dropped_stamps += int((~stamped).sum())
        t, x, hv, ok = t[stamped], x[stamped], np.where(np.isfinite(hv[stamped]), hv[stamped], 0.0), ok[stamped]
        _check_increasing(np.concatenate([self._t[-1:], t]), self.what)
        t_all = np.concatenate([self._t, t])
        # Gap bookkeeping on the new intervals only (the last old stamp joins the new ones).
        new_from = max(0, self._t.size - 1)
        long_idx, report = _gap_intervals(t_all[new_from:], self.period)
        self.gaps.bridged_gaps += report.bridged_gaps
        self.gaps.bridged_samples += report.bridged_samples
        self.gaps.long_gaps += report.long_gaps
        self.gaps.invalid_samples += int((~ok).sum())
        self._long += report.long_gaps
        self._t, self._x = t_all, np.vstack([self._x, x])
        self._h, self._ok = np.vstack([self._h, hv]), np.concatenate([self._ok, ok])
        if self._t.size == 0:
            return self._empty()
        if self._t0 is None:
            self._t0 = float(self._t[0])
        w = self.kernel.half_width_s
        if self._t.size < 2:
            return self._empty()
        # Final grid points: two stamps beyond the support have arrived (the bridging cubic's too).
        t_end = self._t[-2]
        last_k = int(np.ceil((t_end - w - self._t0) * self.rate_hz - 1e-9)) - 1
        if last_k < self._next_k:
            return self._empty()
        grid = self._t0 + np.arange(self._next_k, last_k + 1) / self.rate_hz
        t, x, ok, hv = _bridge(self._t, np.where(np.isfinite(self._x), self._x, 0.0), self._ok, self._h,
                               self.period)
        long_all, _ = _gap_intervals(t, self.period)
        y, h, bad = _evaluate(t, x, ok, _weights(t, self.period, long_all), hv, grid, self.kernel)
        good = (bad == 0) & (grid - w > self._t0) & (grid + w < t_end) & ~_long_gap_mask(grid, self._long, w)
        self._next_k = last_k + 1
        self._trim()
        return Resampled(time_s=grid, values=y, held=h, valid=good, rate_hz=self.rate_hz,
                         input_rate_hz=self.input_rate_hz, gaps=report)

    def _trim(self) -> None:
        """Keep the samples the next grid point's support (and their neighbours) needs."""
        next_t = self._t0 + self._next_k / self.rate_hz
        cut = max(0, int(np.searchsorted(self._t, next_t - self.kernel.half_width_s)) - 2)
        if cut:
            self._t, self._x, self._h, self._ok = self._t[cut:], self._x[cut:], self._h[cut:], self._ok[cut:]
        self._long = [(a, b) for a, b in self._long if b >= next_t - self.kernel.half_width_s]

    def _empty(self) -> Resampled:
        return Resampled(time_s=np.empty(0), values=np.empty((0, self._k)), held=np.empty((0, self._j)),
                         valid=np.empty(0, dtype=bool), rate_hz=self.rate_hz, input_rate_hz=self.input_rate_hz,
                         gaps=GapReport())
