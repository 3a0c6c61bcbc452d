"""Irregular sensor streams onto the identifiers' uniform time grid, offline and streaming.

A real IMU delivers samples at whatever rate its driver chose, with jittered stamps and dropped
samples. :func:`resample` puts such a stream on the uniform grid ``t0 + k / rate_hz`` (``t0`` the
first stamp; the rate a multiple of 200 Hz near the input's, :func:`grid_rate_hz`) in two steps:

1. a local cubic (Lagrange through the two stamps each side) reads the stream at the points of a
   uniform lattice ``LATTICE`` times finer than the grid and at least as fine as the input. The
   stamps are taken as the true sample times, so jitter costs nothing, and a short gap is bridged
   by the same cubic over its neighbours;
2. a zero-phase windowed-sinc FIR on the lattice (the anti-alias filter: cutoff
   ``ANTI_ALIAS_FRACTION`` of the lower of the input and grid Nyquist frequencies, Kaiser window,
   ``KERNEL_ZEROS`` zero crossings each side, unit DC gain so gravity stays exact; flat to 1e-3 up
   to 0.32 of the lower rate) is evaluated at the grid points.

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

from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage, special

from road_id.errors import UserError

MIN_INPUT_RATE_HZ = 50.0
GRID_BASE_HZ = 200.0  # the learned identifiers run at 200 Hz: grids are multiples of it
ANTI_ALIAS_FRACTION = 0.8  # cutoff as a fraction of the lower Nyquist frequency
KERNEL_ZEROS = 12  # zero crossings of the sinc on each side
KAISER_BETA = 8.0
GAP_FACTOR = 1.5  # an interval longer than this many periods has missing samples
MAX_BRIDGED_SAMPLES = 4  # missing samples bridged per gap; more mask and reset
_BLOCK = 50_000  # grid points resampled at a time


def grid_rate_hz(input_rate_hz: float, base_hz: float = GRID_BASE_HZ) -> float:
    """Grid rate for an input rate: the nearest integer multiple of ``base_hz`` (>= base)."""
    # Halfway rates (500 Hz) go down: the grid never claims more than the input holds.
    return base_hz * max(1, int(np.floor(input_rate_hz / base_hz + 0.5 - 1e-3)))


@dataclass(frozen=True)
class Kernel:
    """Anti-alias FIR on the lattice: taps at offsets ``-half_taps..half_taps`` lattice steps."""

    cutoff_hz: float
    grid_hz: float
    lattice_hz: float
    taps: np.ndarray

    @classmethod
    def for_rates(cls, input_rate_hz: float, grid_rate_hz: float) -> "Kernel":
        cutoff = ANTI_ALIAS_FRACTION * 0.5 * min(input_rate_hz, grid_rate_hz)
        lattice = grid_rate_hz * max(1, int(np.ceil(0.98 * input_rate_hz / grid_rate_hz)))
        half = int(np.ceil(KERNEL_ZEROS / (2.0 * cutoff) * lattice))
        j = np.arange(-half, half + 1)
        x = j / (half + 1.0)
        taps = np.sinc(2.0 * cutoff * j / lattice) * special.i0(KAISER_BETA * np.sqrt(1.0 - x * x))
        return cls(
            cutoff_hz=cutoff,
            grid_hz=float(grid_rate_hz),
            lattice_hz=float(lattice),
            taps=taps / taps.sum(),
        )

    @property
    def half_taps(self) -> int:
        return (self.taps.size - 1) // 2

    @property
    def step(self) -> int:
        """Lattice points per grid point."""
        return int(round(self.lattice_hz / self.grid_hz))

    @property
    def half_width_s(self) -> float:
        return self.half_taps / self.lattice_hz


@dataclass
class GapReport:
    """What the resampler did about missing samples. Times are stamps (s)."""

    bridged_gaps: int = 0
    bridged_samples: int = 0  # missing samples bridged inside short gaps
    long_gaps: list[tuple[float, float]] = field(
        default_factory=list
    )  # (last stamp before, first after)
    dropped_stamps: int = 0  # samples without a finite stamp (left out)
    invalid_samples: int = 0  # stamped samples with a non-finite or invalid value (masked)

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
            out.append(
                f"{self.dropped_stamps} {what} sample(s) without a finite time stamp were left out"
            )
        if self.bridged_gaps:
            out.append(
                f"{self.bridged_samples} missing {what} sample(s) in {self.bridged_gaps} "
                f"short gap(s) "
                f"were bridged"
            )
        for a, b in self.long_gaps:
            out.append(f"{what} gap of {b - a:.3f} s from t = {a:.3f} s: no estimate across it")
        return out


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
    """The nominal sample period: ``1 / input_rate_hz`` when given, else the median stamp interval.

    Raises a UserError below ``MIN_INPUT_RATE_HZ``.
    """
    period = 1.0 / input_rate_hz if input_rate_hz else float(np.median(np.diff(time_s)))
    if not np.isfinite(period) or 1.0 / period < MIN_INPUT_RATE_HZ * (1.0 - 1e-6):
        raise UserError(
            f"{what}: sample rate {1.0 / period:.1f} Hz is below the {MIN_INPUT_RATE_HZ:g} Hz the "
            "identifiers need"
        )
    return period


def _gap_intervals(time_s: np.ndarray, period: float) -> tuple[np.ndarray, GapReport]:
    """Indices i of long gaps (between stamps i and i + 1) and the report of all gaps."""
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
    hv: np.ndarray,
    long_idx: np.ndarray,
    times: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The stream at ``times``: cubic through stamps i-1..i+2 around each time (t_i <= T < t_i+1).

    Valid where all four stamps exist and are valid and no long gap lies between them; held
    channels are linear between stamps i and i+1.
    """
    n = t.size
    i = np.searchsorted(t, times, side="right") - 1
    inside = (i >= 1) & (i + 2 <= n - 1)
    nodes = np.clip(i[:, None] + np.arange(-1, 3)[None, :], 0, n - 1)
    tt = t[nodes]
    lag = np.ones((times.size, 4))
    with np.errstate(invalid="ignore", divide="ignore"):
        for a in range(4):
            for b in range(4):
                if a != b:
                    lag[:, a] *= (times - tt[:, b]) / (tt[:, a] - tt[:, b])
    lag[~inside] = 0.0
    xs = np.where(ok[:, None], x, 0.0)
    values = np.einsum("ma,mac->mc", lag, xs[nodes])
    long_before = np.concatenate([[0], np.cumsum(np.isin(np.arange(n - 1), long_idx))])
    spans_long = long_before[np.clip(i + 2, 0, n - 1)] - long_before[np.clip(i - 1, 0, n - 1)] > 0
    valid = inside & np.all(ok[nodes], axis=1) & ~spans_long
    values[~valid] = 0.0
    lo, hi = np.clip(i, 0, n - 1), np.clip(i + 1, 0, n - 1)
    with np.errstate(invalid="ignore", divide="ignore"):
        frac = np.where(hi > lo, (times - t[lo]) / (t[hi] - t[lo]), 0.0)
    held = hv[lo] + (hv[hi] - hv[lo]) * np.clip(frac, 0.0, 1.0)[:, None]
    return values, valid, held


def _filter(
    lattice: np.ndarray, lat_valid: np.ndarray, kernel: Kernel, first: int, count: int
) -> tuple[np.ndarray, np.ndarray]:
    """FIR outputs at lattice indices ``first + step * m`` (m < count) of a lattice array."""
    centre = first + kernel.step * np.arange(count)
    # A direct correlation (fixed summation order: chunked and whole-record runs agree exactly).
    full = ndimage.correlate1d(lattice, kernel.taps, axis=0, mode="constant")
    bad = np.concatenate([[0], np.cumsum(~lat_valid)])
    valid = bad[centre + kernel.half_taps + 1] - bad[centre - kernel.half_taps] == 0
    return full[centre], valid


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
    long_idx, report = _gap_intervals(t, period)
    # Times from the first stamp: epoch stamps (~1.7e9 s) resolve only ~0.2 us.
    origin = float(t[0])
    t = t - origin
    report.dropped_stamps = int((~stamped).sum())
    report.invalid_samples = int((~ok).sum())
    n_out = int(np.floor(t[-1] * f_out + 1e-9)) + 1
    pad = kernel.half_taps
    hv = np.where(np.isfinite(hv), hv, 0.0)
    y = np.empty((n_out, x.shape[1]))
    h = np.empty((n_out, hv.shape[1]))
    good = np.empty(n_out, dtype=bool)
    for m0 in range(0, n_out, _BLOCK):  # in blocks: an hour at 4 kHz stays small in memory
        m1 = min(n_out, m0 + _BLOCK)
        lat_index = np.arange(kernel.step * m0 - pad, kernel.step * (m1 - 1) + pad + 1)
        lat, lat_ok, lat_held = _read_lattice(
            t, x, ok, hv, long_idx, lat_index / kernel.lattice_hz
        )
        y[m0:m1], good[m0:m1] = _filter(lat, lat_ok, kernel, pad, m1 - m0)
        h[m0:m1] = lat_held[pad + kernel.step * np.arange(m1 - m0)]
    grid = origin + np.arange(n_out) / f_out
    return Resampled(
        time_s=grid,
        values=y,
        held=h,
        valid=good,
        rate_hz=f_out,
        input_rate_hz=1.0 / period,
        gaps=report,
    )


class StreamingResampler:
    """:func:`resample` chunk by chunk: the same grid and the same numbers, for a live stream.

    The nominal input rate must be known (the node's ``input_rate_hz``) so that the grid, the
    filter and the gap classification do not depend on how much of the stream has been seen.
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
        self._ok = np.empty(0, dtype=bool)
        self._t0: float | None = None
        self._origin: float | None = None  # first stamp: kept times are relative to it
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
        t, x, hv, ok = (
            t[stamped],
            x[stamped],
            np.where(np.isfinite(hv[stamped]), hv[stamped], 0.0),
            ok[stamped],
        )
        if self._origin is None and t.size:
            # Epoch stamps (~1.7e9 s) resolve only ~0.2 us: work from the first stamp.
            self._origin = float(t[0])
        origin = self._origin or 0.0
        _check_increasing(np.concatenate([self._t[-1:] + origin, t]), self.what)
        _, report = _gap_intervals(np.concatenate([self._t[-1:] + origin, t]), self.period)
        t = t - origin
        report.invalid_samples = int((~ok).sum())
        self.gaps.merge(report)
        self._t, self._x = np.concatenate([self._t, t]), np.vstack([self._x, x])
        self._h, self._ok = np.vstack([self._h, hv]), np.concatenate([self._ok, ok])
        if self._t.size < 4:
            return self._empty(report)
        if self._t0 is None:
            self._t0 = float(self._t[0])
        kern = self.kernel
        # Final grid points: the cubic's two stamps beyond the filter support have arrived.
        limit = (
            self._t[-2] - self._t0
        ) * kern.lattice_hz - kern.half_taps  # lattice index of the last centre
        last = int(np.ceil(limit / kern.step - 1e-9)) - 1
        if last < self._next:
            return self._empty(report)
        count = last - self._next + 1
        first_lat = kern.step * self._next - kern.half_taps
        lat_index = np.arange(first_lat, kern.step * last + kern.half_taps + 1)
        long_idx, _ = _gap_intervals(self._t, self.period)
        lat, lat_ok, lat_held = _read_lattice(
            self._t, self._x, self._ok, self._h, long_idx, self._t0 + lat_index / kern.lattice_hz
        )
        y, good = _filter(lat, lat_ok, kern, kern.half_taps, count)
        grid = origin + (self._t0 + np.arange(self._next, last + 1) / self.rate_hz)
        h = lat_held[kern.half_taps + kern.step * np.arange(count)]
        self._next = last + 1
        self._trim()
        return Resampled(
            time_s=grid,
            values=y,
            held=h,
            valid=good,
            rate_hz=self.rate_hz,
            input_rate_hz=self.input_rate_hz,
            gaps=report,
        )

    def _trim(self) -> None:
        """Keep the stamps the next grid point's filter support (and its cubics) needs."""
        kern = self.kernel
        first_t = self._t0 + (kern.step * self._next - kern.half_taps) / kern.lattice_hz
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
