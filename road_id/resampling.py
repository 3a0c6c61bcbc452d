"""Irregular sensor streams onto the identifiers' uniform time grid, offline and streaming.

A real IMU delivers samples at whatever rate its driver chose, with jittered stamps and dropped
samples. :func:`resample` puts such a stream on the uniform grid ``t0 + k / rate_hz`` (``t0`` the
first stamp; the rate a multiple of 200 Hz near the input's, :func:`grid_rate_hz`) in two steps:

1. a local cubic (Lagrange through the two stamps each side) reads the stream at the points of
   its own nominal lattice ``t0 + k / f_in`` (``f_in`` the nominal input rate). A stamp lies
   within its jitter of its lattice point, so the cubic only moves it by that small offset and
   is nearly exact; the stamps are taken as the true sample times, and a missing sample of a
   short gap is bridged by the same cubic over its neighbours;
2. a Kaiser-windowed sinc (the anti-alias filter: cutoff ``ANTI_ALIAS_FRACTION`` of the lower of
   the input and grid Nyquist frequencies, ``KERNEL_ZEROS`` zero crossings each side) is
   evaluated from the lattice at each grid point's own offset and normalised there to unit
   sum, so gravity stays exact. Uniform input comes out flat to 1e-3 up to 0.32 of the lower of
   the input and grid rates, at any input rate (any ratio of the rates). Jitter costs some
   gain near that edge (0.2 ms at 400 Hz: -4 % and 3 % of noise at 0.3 of the rate). So does
   a stream whose true rate is off the nominal one: its stamps then drift across the lattice
   and the cubic reads between samples (0.1 % off: -14 % at 0.3 of the rate). Offline, the
   default nominal rate is the stamps' own (a line fitted through them), which follows the
   stream's clock; the node measures it the same way over a stream's first 2 s.

Gaps: an interval of more than ``GAP_FACTOR`` nominal periods misses ``round(dt / period) - 1``
samples. Up to ``MAX_BRIDGED_SAMPLES`` of them are bridged and counted; a longer gap masks every
grid point whose filter support reaches into it (no road is invented there), as do an invalid
(non-finite) sample and a support that leaves the record. Stamps that go backwards, and inputs
slower than ``MIN_INPUT_RATE_HZ``, are a :class:`~road_id.errors.UserError`.

Every value depends only on the stamps near it, so :class:`StreamingResampler` computes the same
numbers chunk by chunk: a grid point is emitted once two stamps beyond its filter support have
arrived (latency: the filter half-width plus about two samples).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from scipy import special

from road_id.errors import UserError
from road_id.gap_report import GapReport
from road_id.series import bridge_nonfinite, nonfinite_runs_s, stamp_period_s

MIN_INPUT_RATE_HZ = 50.0
GRID_BASE_HZ = 200.0  # the learned identifiers run at 200 Hz: grids are multiples of it
ANTI_ALIAS_FRACTION = 0.8  # cutoff as a fraction of the lower Nyquist frequency
KERNEL_ZEROS = 12  # zero crossings of the sinc on each side
KAISER_BETA = 8.0
GAP_FACTOR = 1.5  # an interval longer than this many periods has missing samples
MAX_BRIDGED_SAMPLES = 4  # missing samples bridged per gap; more mask and reset
# Grid points a record may have beyond twice its samples (masked gaps cost memory too): a stamp
# off by years would otherwise allocate the grid across it (2.8 h of gap at a 1 kHz grid).
MAX_EMPTY_GRID_POINTS = 10_000_000
_BLOCK = 50_000  # grid points resampled at a time
_TAP_BLOCK = 4096  # grid points weighed at a time
_DIAG = np.arange(4)
_EYE4 = np.eye(4)


def grid_rate_hz(input_rate_hz: float, base_hz: float = GRID_BASE_HZ) -> float:
    """Grid rate for an input rate: the nearest integer multiple of ``base_hz`` (>= base)."""
    # Halfway rates (500 Hz) take the lower multiple.
    return base_hz * max(1, int(np.floor(input_rate_hz / base_hz + 0.5 - 1e-3)))


@dataclass(frozen=True)
class Kernel:
    """The anti-alias interpolator from the input's nominal lattice to the grid.

    A Kaiser-windowed sinc (window less its pedestal) of cutoff ``cutoff_hz`` and half-width
    ``half_taps + 1`` lattice periods, evaluated at each grid point's own offset from the
    lattice (``2 * half_taps + 2`` taps) and normalised there to unit sum, so that a constant
    passes exactly.
    """

    cutoff_hz: float
    grid_hz: float
    lattice_hz: float  # the input's nominal rate: lattice point k is at t0 + k / lattice_hz
    half_taps: int

    @classmethod
    def for_rates(cls, input_rate_hz: float, grid_rate_hz: float) -> "Kernel":
        """Build the kernel from an input (lattice) rate to a grid rate (Hz)."""
        cutoff = ANTI_ALIAS_FRACTION * 0.5 * min(input_rate_hz, grid_rate_hz)
        half = int(np.ceil(KERNEL_ZEROS / (2.0 * cutoff) * input_rate_hz))
        return cls(
            cutoff_hz=cutoff,
            grid_hz=float(grid_rate_hz),
            lattice_hz=float(input_rate_hz),
            half_taps=half,
        )

    @property
    def n_taps(self) -> int:
        """Taps per grid point: every lattice point within the half-width."""
        return 2 * self.half_taps + 2

    @property
    def half_width_s(self) -> float:
        """Reach (s) of the kernel either side of a grid point."""
        return (self.half_taps + 1) / self.lattice_hz

    def first_tap(self, grid_index: np.ndarray) -> np.ndarray:
        """Lattice index of the first tap of each grid point (int array)."""
        return self._position(grid_index)[0] - self.half_taps

    def _position(self, grid_index: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        r = np.asarray(grid_index, dtype=float) * (self.lattice_hz / self.grid_hz)
        base = np.floor(r)
        return base.astype(np.int64), r - base

    def weights(self, grid_index: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """First tap (lattice index) and the (m, n_taps) weights of each grid point."""
        base, frac = self._position(grid_index)
        # Grid points share few offsets when the rates are commensurate: weigh each once.
        phases, which = np.unique(frac, return_inverse=True)
        s = phases[:, None] + (self.half_taps - np.arange(self.n_taps))[None, :]
        x = s / (self.half_taps + 1.0)
        # The window less its pedestal (its value at the edge), so that a tap fades to zero as
        # it leaves the support: the weights are continuous in the grid point's offset.
        window = special.i0(KAISER_BETA * np.sqrt(np.clip(1.0 - x * x, 0.0, None))) - 1.0
        w = np.sinc(2.0 * self.cutoff_hz * s / self.lattice_hz) * window
        total = np.zeros(phases.size)
        for j in range(self.n_taps):  # fixed summation order: chunked runs agree exactly
            total += w[:, j]
        return base - self.half_taps, (w / total[:, None])[which.ravel()]


@dataclass
class Resampled:
    """Samples on the uniform grid; ``valid`` is False where no trustworthy value exists."""

    time_s: np.ndarray
    values: np.ndarray  # (m, k) kernel-resampled channels
    held: np.ndarray  # (m, j) linearly interpolated channels (e.g. speed)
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
        raise UserError(
            f"{what}: time stamps go backwards or repeat at {back.size} sample(s), first at "
            f"sample {i + 1} counting from 1 (t = {time_s[i]:.6f} s after "
            f"{time_s[i - 1]:.6f} s); sort or fix the stamps"
        )


def _check_increasing(time_s: np.ndarray, what: str) -> None:
    back = np.flatnonzero(np.diff(time_s) <= 0)
    if back.size:
        i = int(back[0]) + 1
        raise UserError(
            f"{what}: time stamps go backwards or repeat (t = {time_s[i]:.6f} s after "
            f"{time_s[i - 1]:.6f} s); sort or fix the stamps"
        )


def nominal_period_s(
    time_s: np.ndarray, input_rate_hz: float | None = None, what: str = "input"
) -> float:
    """Return the nominal period (s): ``1 / input_rate_hz`` if given, else the stamps' own.

    The stamps' period is :func:`road_id.series.stamp_period_s` (a fit through them, not
    thrown off by jitter or dropped samples). Raises a UserError below ``MIN_INPUT_RATE_HZ``.
    """
    period = 1.0 / input_rate_hz if input_rate_hz else stamp_period_s(time_s)
    if not np.isfinite(period) or 1.0 / period < MIN_INPUT_RATE_HZ * (1.0 - 1e-6):
        raise UserError(
            f"{what}: sample rate {1.0 / period:.1f} Hz is below the {MIN_INPUT_RATE_HZ:g} Hz the "
            "identifiers need"
        )
    return period


def _gap_intervals(time_s: np.ndarray, period: float) -> tuple[np.ndarray, GapReport]:
    """Return the indices i of long gaps (stamps i to i + 1) and the report of all gaps."""
    dt = np.diff(time_s)
    missing = np.where(dt > GAP_FACTOR * period, np.rint(dt / period).astype(int) - 1, 0)
    missing = np.maximum(missing, 0)
    long = missing > MAX_BRIDGED_SAMPLES
    short = (missing > 0) & ~long
    idx = np.flatnonzero(long)
    report = GapReport(
        bridged_gaps=int(short.sum()),
        bridged_samples=int(missing[short].sum()),
        long_gaps=[(float(time_s[i]), float(time_s[i + 1])) for i in idx],
    )
    return idx, report


def _read_lattice(
    t: np.ndarray,
    x: np.ndarray,
    ok: np.ndarray,
    long_idx: np.ndarray,
    times: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Read the stream at ``times``: cubic through stamps i-1..i+2 (t_i <= T < t_i+1).

    Valid where all four stamps exist and are valid and no long gap lies between them.
    """
    n = t.size
    if n < 4:  # no cubic anywhere
        return np.zeros((times.size, x.shape[1])), np.zeros(times.size, dtype=bool)
    i = np.searchsorted(t, times, side="right") - 1
    inside = (i >= 1) & (i + 2 <= n - 1)
    # Four distinct stamps everywhere (outside points are masked below), so no zero divisor.
    nodes = np.clip(i - 1, 0, n - 4)[:, None] + np.arange(4)[None, :]
    tt = t[nodes]
    d = np.broadcast_to((times[:, None] - tt)[:, None, :], (times.size, 4, 4)).copy()
    d[:, _DIAG, _DIAG] = 1.0
    den = tt[:, :, None] - tt[:, None, :] + _EYE4
    lag = np.prod(d, axis=2) / np.prod(den, axis=2)
    lag[~inside] = 0.0
    xs = np.where(ok[:, None], x, 0.0)
    values = np.einsum("ma,mac->mc", lag, xs[nodes])
    is_long = np.zeros(max(n - 1, 0), dtype=int)
    is_long[long_idx] = 1
    long_before = np.concatenate([[0], np.cumsum(is_long)])
    spans_long = long_before[nodes[:, 3]] - long_before[nodes[:, 0]] > 0
    valid = inside & np.all(ok[nodes], axis=1) & ~spans_long
    values[~valid] = 0.0
    return values, valid


def _check_span(t: np.ndarray, f_out: float, what: str) -> None:
    """UserError when the stamps (s from the first) span far more grid than there are samples."""
    if t[-1] * f_out <= 2 * t.size + MAX_EMPTY_GRID_POINTS:
        return
    i = int(np.argmax(np.diff(t)))
    raise UserError(
        f"{what}: {t.size} samples span {t[-1]:.6g} s; the gap of {t[i + 1] - t[i]:.6g} s after "
        f"sample {i + 1} is too long to lay on one grid (a wrong time stamp? or split the record "
        "there)"
    )


def _linear(t: np.ndarray, hv: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Held channels at ``times``: linear between the stamps either side (clamped at the ends)."""
    lo = np.clip(np.searchsorted(t, times, side="right") - 1, 0, t.size - 2)
    frac = np.clip((times - t[lo]) / (t[lo + 1] - t[lo]), 0.0, 1.0)
    return hv[lo] + (hv[lo + 1] - hv[lo]) * frac[:, None]


def _interpolate(
    t: np.ndarray,
    x: np.ndarray,
    ok: np.ndarray,
    long_idx: np.ndarray,
    t0: float,
    kernel: Kernel,
    grid_index: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Grid points ``grid_index`` (at ``t0 + m / grid_hz``): values (m, k) and validity (m,).

    The stream is read onto the lattice points the kernels reach (the cubic, over the offset
    of each lattice point from its nearest stamp: the jitter, or a bridged gap), then weighed.
    """
    first, w = kernel.weights(grid_index)
    lat_first = int(first[0])
    lat_index = np.arange(lat_first, int(first[-1]) + kernel.n_taps)
    lat, lat_ok = _read_lattice(t, x, ok, long_idx, t0 + lat_index / kernel.lattice_hz)
    rows = first - lat_first
    windows = sliding_window_view(lat, kernel.n_taps, axis=0)  # (lattice, k, taps), no copy
    y = np.empty((grid_index.size, x.shape[1]))
    for a in range(0, rows.size, _TAP_BLOCK):  # the gathered windows stay a few MB
        b = a + _TAP_BLOCK
        # einsum sums each point's taps in the same order however the record is chunked
        y[a:b] = np.einsum("mkj,mj->mk", windows[rows[a:b]], w[a:b])
    bad = np.concatenate([[0], np.cumsum(~lat_ok)])
    return y, bad[rows + kernel.n_taps] - bad[rows] == 0


def resample(
    time_s: np.ndarray,
    values: np.ndarray,
    *,
    held: np.ndarray | None = None,
    valid: np.ndarray | None = None,
    rate_hz: float | None = None,
    input_rate_hz: float | None = None,
    what: str = "input",
) -> Resampled:
    """Resample a whole record onto ``t0 + k / rate_hz`` (default: :func:`grid_rate_hz`).

    ``values`` (n, k) go through the anti-alias filter; ``held`` (n, j) channels (speed) are
    interpolated linearly. ``valid`` marks good input samples (non-finite values are bad anyway);
    ``input_rate_hz`` is the nominal rate (default: from the median stamp interval).
    """
    t = np.asarray(time_s, dtype=float).ravel()
    x = np.asarray(values, dtype=float).reshape(t.size, -1)
    hv = (
        np.empty((t.size, 0))
        if held is None
        else np.asarray(held, dtype=float).reshape(t.size, -1)
    )
    ok = np.all(np.isfinite(x), axis=1)
    if valid is not None:
        ok &= np.asarray(valid, dtype=bool)
    stamped = np.isfinite(t)
    t, x, hv, ok = t[stamped], x[stamped], hv[stamped], ok[stamped]
    check_stamps(t, what)
    period = nominal_period_s(t, input_rate_hz, what)
    f_out = float(rate_hz) if rate_hz else grid_rate_hz(1.0 / period)
    kernel = Kernel.for_rates(1.0 / period, f_out)
    _check_span(t - t[0], f_out, what)
    long_idx, report = _gap_intervals(t, period)
    report.dropped_stamps = int((~stamped).sum())
    report.invalid_samples = int((~ok).sum())
    # Times from the first stamp: epoch stamps (~1.7e9 s) resolve only ~0.2 us.
    origin = float(t[0])
    t = t - origin
    n_out = int(np.floor(t[-1] * f_out + 1e-9)) + 1
    # A NaN speed is unknown, not standstill: as 0 it would shift every later distance.
    bad_held = ~np.all(np.isfinite(hv), axis=1)
    if bad_held.any():
        report.held_nonfinite = int(bad_held.sum())
        report.held_longest_s = nonfinite_runs_s(t, np.where(bad_held, np.nan, 0.0))[1]
        hv = np.column_stack([bridge_nonfinite(t, c) for c in hv.T])
    y = np.empty((n_out, x.shape[1]))
    good = np.empty(n_out, dtype=bool)
    for m0 in range(0, n_out, _BLOCK):  # in blocks: an hour at 4 kHz stays small in memory
        m = np.arange(m0, min(n_out, m0 + _BLOCK))
        y[m], good[m] = _interpolate(t, x, ok, long_idx, 0.0, kernel, m)
    grid = np.arange(n_out) / f_out
    return Resampled(
        time_s=origin + grid,
        values=y,
        held=_linear(t, hv, grid),
        valid=good,
        rate_hz=f_out,
        input_rate_hz=1.0 / period,
        gaps=report,
    )


class StreamingResampler:
    """:func:`resample` chunk by chunk: the same grid and the same numbers, for a live stream.

    The nominal input rate must be known before the first sample (the node measures it over
    a record's first 2 s, :class:`road_id.streaming.RateGate`) so that the grid, the filter
    and the gap classification do not depend on how much of the stream has been seen.
    """

    def __init__(
        self,
        input_rate_hz: float,
        n_values: int,
        n_held: int = 0,
        rate_hz: float | None = None,
        what: str = "input",
    ) -> None:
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
        self._held_nonfinite = 0  # in the samples being pushed (for their GapReport)
        self._ok = np.empty(0, dtype=bool)
        self._t0: float | None = None
        self._origin: float | None = None  # the first stamp: kept times are relative to it
        self._next = 0

    @property
    def latency_s(self) -> float:
        """Least delay (s) from a grid time to its emission: filter half-width plus 2 samples."""
        return self.kernel.half_width_s + 2.0 * self.period

    def push(
        self,
        time_s: np.ndarray,
        values: np.ndarray,
        held: np.ndarray | None = None,
        valid: np.ndarray | None = None,
    ) -> Resampled:
        """Add samples; returns the grid points that became final (possibly none)."""
        t = np.asarray(time_s, dtype=float).ravel()
        x = np.asarray(values, dtype=float).reshape(t.size, self._k)
        hv = (
            np.zeros((t.size, self._j))
            if held is None
            else np.asarray(held, dtype=float).reshape(t.size, self._j)
        )
        ok = np.all(np.isfinite(x), axis=1)
        if valid is not None:
            ok &= np.asarray(valid, dtype=bool)
        stamped = np.isfinite(t)
        self.gaps.dropped_stamps += int((~stamped).sum())
        t, x, hv, ok = t[stamped], x[stamped], self._hold_last_finite(hv[stamped]), ok[stamped]
        if self._origin is None and t.size:
            # Epoch stamps (~1.7e9 s) resolve only ~0.2 us: work from the first stamp.
            self._origin = float(t[0])
        t = t - (self._origin or 0.0)
        _check_increasing(np.concatenate([self._t[-1:], t]), self.what)
        _, report = _gap_intervals(np.concatenate([self._t[-1:], t]), self.period)
        report.invalid_samples = int((~ok).sum())
        report.held_nonfinite, self._held_nonfinite = self._held_nonfinite, 0
        self.gaps.merge(report)
        self._t, self._x = np.concatenate([self._t, t]), np.vstack([self._x, x])
        self._h, self._ok = np.vstack([self._h, hv]), np.concatenate([self._ok, ok])
        if self._t.size < 4:
            return self._empty(report)
        if self._t0 is None:
            self._t0 = float(self._t[0])
        # Final grid points: the cubics of their last taps have two stamps beyond them.
        kern = self.kernel
        upper = int(np.floor((self._t[-1] - self._t0) * self.rate_hz)) + 2
        m = np.arange(self._next, max(self._next, upper))
        last_tap = self._t0 + (kern.first_tap(m) + kern.n_taps - 1) / kern.lattice_hz
        m = m[last_tap < self._t[-2]]
        if m.size == 0:
            return self._empty(report)
        long_idx, _ = _gap_intervals(self._t, self.period)
        y, good = _interpolate(self._t, self._x, self._ok, long_idx, self._t0, kern, m)
        grid = self._t0 + m / self.rate_hz
        h = _linear(self._t, self._h, grid)
        self._next = int(m[-1]) + 1
        self._trim()
        return Resampled(
            time_s=self._origin + grid,
            values=y,
            held=h,
            valid=good,
            rate_hz=self.rate_hz,
            input_rate_hz=self.input_rate_hz,
            gaps=report,
        )

    def _hold_last_finite(self, hv: np.ndarray) -> np.ndarray:
        """Non-finite held values (a NaN speed) as the last finite one before them (causal).

        Offline the speed is interpolated across them; live the next finite value is not known
        yet, and 0 would read as standstill and shift every later distance.
        """
        bad = ~np.isfinite(hv)
        if not bad.any():
            return hv
        self._held_nonfinite = int(bad.any(axis=1).sum())
        out = hv.copy()
        for j in range(out.shape[1]):
            col = out[:, j]
            prev = self._h[-1, j] if len(self._h) else np.nan
            filled = np.concatenate([[prev], col])
            ok = np.isfinite(filled)
            last = np.maximum.accumulate(np.where(ok, np.arange(filled.size), 0))
            col[:] = np.where(ok[last], filled[last], 0.0)[1:]
        return out

    def _trim(self) -> None:
        """Keep the stamps the next grid point's taps (and their cubics) need."""
        kern = self.kernel
        first_t = self._t0 + kern.first_tap(np.array([self._next]))[0] / kern.lattice_hz
        cut = max(0, int(np.searchsorted(self._t, first_t, side="right")) - 3)
        if cut:
            self._t, self._x, self._h, self._ok = (
                self._t[cut:],
                self._x[cut:],
                self._h[cut:],
                self._ok[cut:],
            )

    def _empty(self, report: GapReport) -> Resampled:
        return Resampled(
            time_s=np.empty(0),
            values=np.empty((0, self._k)),
            held=np.empty((0, self._j)),
            valid=np.empty(0, dtype=bool),
            rate_hz=self.rate_hz,
            input_rate_hz=self.input_rate_hz,
            gaps=report,
        )
