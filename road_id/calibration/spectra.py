"""Measured body-response spectra of a drive: tapered periodograms of near-constant-speed segments.

A drive is cut into non-overlapping segments of ``SEGMENT_S`` seconds where every sample is valid
and the speed stays within ``SPEED_TOLERANCE`` of its segment mean (the model takes the speed
of each quarter of the segment, weighted by the taper's energy in it). Each segment gives the
cross-periodogram matrix of the measured channels (Hann taper, mean removed), one-sided, in
(unit)^2/Hz. Only every other Fourier bin in ``BAND_HZ`` is kept: Hann-tapered bins one apart are
strongly correlated (squared coherence 4/9), two apart nearly independent (1/36), so the kept
bins of all segments are independent complex-Wishart draws with one degree of freedom each, the
assumption of the Whittle likelihood (docs/calibration.md).

Channels, in this order, and how the model predicts them from the body FRF
``H = [z5'', z6'', z7'']`` per wheel input (:func:`channel_frf`):

* body layout (``Measurements.body_acc``): ``z5''`` (m/s^2), ``z6''`` if roll is measured, ``z7''``
  (rad/s^2);
* IMU layout (``Measurements.imu``): vertical specific force at the mounting point
  ``z5'' + y z6'' - x z7''`` (m/s^2, its mean, g, removed per segment), roll rate if measured and
  pitch rate (rad/s, ``H / (j w)``): the gyro itself rather than its smoothed derivative.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from road_id.calibration.errors import CalibrationError
from road_id.errors import UserError
from road_id.series import runs
from road_id.signals import Measurements

SEGMENT_S = 8.0
BAND_HZ = (0.5, 20.0)
SPEED_TOLERANCE = 0.15
SPEED_NODES = 4  # a segment is modelled at the speeds of its quarters (quasi-stationary)
KERNEL_HALF_BINS = 3  # the taper's spectral window is integrated over +-3 Fourier bins ...
KERNEL_PER_BIN = 2  # ... at half-bin spacing (as exact as +-4 at quarter bins)
MIN_SPEED_MPS = 3.0
MIN_DISTANCE_M = 300.0


@dataclass(frozen=True)
class ChannelLayout:
    """What was measured: body accelerations or IMU signals, with or without roll."""

    source: str  # 'body' or 'imu'
    has_roll: bool
    imu_position_m: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @property
    def names(self) -> tuple[str, ...]:
        """Names of the measured channels, in column order."""
        if self.source == "body":
            return ("z5''", "z6''", "z7''") if self.has_roll else ("z5''", "z7''")
        return ("f_z", "gyro_x", "gyro_y") if self.has_roll else ("f_z", "gyro_y")


def channel_frf(layout: ChannelLayout, body_frf: np.ndarray, freq_hz: np.ndarray) -> np.ndarray:
    """FRF (F, p, 4) from the wheel inputs to the measured channels (body FRF: F, 3, 4)."""
    if layout.source == "body":
        rows = [0, 1, 2] if layout.has_roll else [0, 2]
        return body_frf[:, rows, :]
    x, y, _ = layout.imu_position_m
    jw = (2j * np.pi * np.asarray(freq_hz, dtype=float))[:, None]
    acc = body_frf[:, 0] + y * body_frf[:, 1] - x * body_frf[:, 2]
    rows = [acc] + ([body_frf[:, 1] / jw] if layout.has_roll else []) + [body_frf[:, 2] / jw]
    return np.stack(rows, axis=1)


@dataclass
class SpectralData:
    """Cross-periodograms (K, F, p, p) of K segments at frequencies (F,) Hz, and their speeds."""

    layout: ChannelLayout
    freq_hz: np.ndarray
    speed_mps: np.ndarray  # (K,) mean speed of each segment
    periodogram: np.ndarray  # (K, F, p, p) complex, one-sided PSD estimates
    segment_s: float
    kernel_offsets_hz: np.ndarray = field(default_factory=lambda: np.zeros(1))
    kernel_weights: np.ndarray = field(default_factory=lambda: np.ones(1))
    weights: np.ndarray | None = None  # (K,) segment weights (a forgetting factor), None = 1
    speed_nodes_mps: np.ndarray | None = None  # (K, Q) speed of each part of a segment
    node_weights: np.ndarray | None = None  # (Q,) the taper's share of energy in each part

    @property
    def segment_weights(self) -> np.ndarray:
        """Weight (K,) of each segment (1 when no weights are set)."""
        return np.ones(self.n_segments) if self.weights is None else self.weights

    @property
    def n_segments(self) -> int:
        """Number of segments K."""
        return int(self.speed_mps.size)

    @property
    def distance_m(self) -> float:
        """Road covered by the segments used (m), unweighted."""
        return float(np.sum(self.speed_mps) * self.segment_s)

    def subset(self, keep: np.ndarray) -> "SpectralData":
        """Return the data of the segments selected by ``keep`` (index or mask over K)."""
        return SpectralData(
            self.layout,
            self.freq_hz,
            self.speed_mps[keep],
            self.periodogram[keep],
            self.segment_s,
            self.kernel_offsets_hz,
            self.kernel_weights,
            None if self.weights is None else self.weights[keep],
            None if self.speed_nodes_mps is None else self.speed_nodes_mps[keep],
            self.node_weights,
        )


def _channels(m: Measurements) -> tuple[ChannelLayout, np.ndarray, np.ndarray]:
    """Return the layout, the (n, p) signals and their per-sample validity."""
    if m.imu is not None:
        gyro = m.imu.gyro_radps
        roll = bool(m.has_roll and np.any(np.isfinite(gyro[:, 0])))
        pos = tuple(float(v) for v in m.imu.position_m)
        cols = [m.imu.specific_force_mps2[:, 2]] + ([gyro[:, 0]] if roll else []) + [gyro[:, 1]]
        layout = ChannelLayout("imu", roll, pos)  # type: ignore[arg-type]
    else:
        roll = bool(m.has_roll)
        cols = [m.body_acc[:, 0]] + ([m.body_acc[:, 1]] if roll else []) + [m.body_acc[:, 2]]
        layout = ChannelLayout("body", roll)
    x = np.column_stack(cols).astype(float)
    ok = m.valid & np.all(np.isfinite(x), axis=1) & np.isfinite(m.speed_mps)
    return layout, x, ok


def segment_starts(
    time_s: np.ndarray, speed_mps: np.ndarray, ok: np.ndarray, n_seg: int
) -> list[int]:
    """First sample of each usable segment: valid, moving, near-constant speed, no time gap."""
    dt = np.diff(time_s)
    step = float(np.median(dt))
    ok = ok & (np.where(np.isfinite(speed_mps), speed_mps, 0.0) >= MIN_SPEED_MPS)
    # A time gap (dropped samples) starts a new run as an invalid sample would.
    gaps = np.flatnonzero(np.abs(dt - step) > 0.25 * step) + 1
    starts = []
    for a, b in runs(ok):
        cuts = [a, *gaps[(gaps > a) & (gaps < b)].tolist(), b]
        for lo, hi in zip(cuts[:-1], cuts[1:]):
            for s in range(lo, hi - n_seg + 1, n_seg):
                u = speed_mps[s : s + n_seg]
                if (u.max() - u.min()) <= 2 * SPEED_TOLERANCE * u.mean():
                    starts.append(s)
    return starts


def spectral_window(window: np.ndarray, fs: float) -> tuple[np.ndarray, np.ndarray]:
    """Offsets (Hz) and weights (sum 1) of the taper's spectral window ``|W(f)|^2``.

    The expected periodogram at ``f`` is ``sum_j weights_j S(f + offsets_j)``: the model is
    smoothed as the taper smooths the data, so notches between the front and rear wheel inputs are
    filled in the model just as leakage fills them in the measurement.
    """
    n = window.size
    offsets = (
        np.arange(-KERNEL_HALF_BINS * KERNEL_PER_BIN, KERNEL_HALF_BINS * KERNEL_PER_BIN + 1)
        * fs
        / (n * KERNEL_PER_BIN)
    )
    phase = np.exp(-2j * np.pi * np.outer(offsets, np.arange(n)) / fs)
    power = np.abs(phase @ window) ** 2
    return offsets, power / power.sum()


class SegmentTransform:
    """Periodograms of ``segment_s`` segments sampled at ``fs`` Hz on the kept bins of the band."""

    def __init__(
        self, fs: float, segment_s: float = SEGMENT_S, band_hz: tuple[float, float] = BAND_HZ
    ) -> None:
        if band_hz[1] >= fs / 2:
            raise UserError(
                f"the calibration band reaches {band_hz[1]:g} Hz; the drive is "
                f"sampled at {fs:g} Hz and needs more than {2 * band_hz[1]:g} Hz"
            )
        self.fs, self.segment_s = float(fs), float(segment_s)
        self.n = int(round(segment_s * fs))
        freq_all = np.fft.rfftfreq(self.n, 1.0 / fs)
        first = int(np.ceil(band_hz[0] * segment_s - 1e-9))
        bins = np.arange(first, freq_all.size, 2)
        self.bins = bins[freq_all[bins] <= band_hz[1] + 1e-9]
        self.freq_hz = freq_all[self.bins]
        self.window = np.hanning(self.n + 2)[1:-1]
        self._scale = 2.0 / (fs * np.sum(self.window**2))
        self.offsets_hz, self.weights = spectral_window(self.window, fs)
        parts = np.array_split(np.arange(self.n), SPEED_NODES)
        energy = np.array([np.sum(self.window[p] ** 2) for p in parts])
        self._parts = parts
        self.node_weights = energy / energy.sum()

    def speed_nodes(self, speed_mps: np.ndarray) -> np.ndarray:
        """Return the mean speed (Q,) of each part of one segment's speed samples (n,)."""
        return np.array([np.mean(speed_mps[p]) for p in self._parts])

    def periodogram(self, segment: np.ndarray) -> np.ndarray:
        """Cross-periodogram (F, p, p) of one segment (n, p), its mean removed."""
        X = np.fft.rfft(self.window[:, None] * (segment - segment.mean(axis=0)), axis=0)[self.bins]
        return self._scale * X[:, :, None] * np.conj(X[:, None, :])

    def data(
        self,
        layout: ChannelLayout,
        speed_nodes: list[np.ndarray] | np.ndarray,
        periodograms: list[np.ndarray],
        weights: np.ndarray | None = None,
    ) -> SpectralData:
        """Spectral data of segments given their speed nodes (K, Q) and periodograms."""
        p = len(layout.names)
        k = len(periodograms)
        nodes = np.asarray(speed_nodes, dtype=float).reshape(k, SPEED_NODES)
        pg = np.asarray(periodograms, dtype=complex).reshape(k, self.bins.size, p, p)
        return SpectralData(
            layout,
            self.freq_hz,
            nodes @ self.node_weights,
            pg,
            self.segment_s,
            self.offsets_hz,
            self.weights,
            weights,
            nodes,
            self.node_weights,
        )


def measured_spectra(
    m: Measurements,
    *,
    segment_s: float = SEGMENT_S,
    band_hz: tuple[float, float] = BAND_HZ,
    min_distance_m: float = MIN_DISTANCE_M,
) -> SpectralData:
    """Periodograms of a drive's usable segments; a CalibrationError when too few are usable."""
    layout, x, ok = _channels(m)
    transform = SegmentTransform(m.rate_hz, segment_s, band_hz)
    n = transform.n
    starts = segment_starts(m.time_s, m.speed_mps, ok, n)
    data = transform.data(
        layout,
        [transform.speed_nodes(m.speed_mps[s : s + n]) for s in starts],
        [transform.periodogram(x[s : s + n]) for s in starts],
    )
    if data.distance_m < min_distance_m:
        moving = float(np.sum(np.where(ok, m.speed_mps, 0.0)) / m.rate_hz)
        raise CalibrationError(
            f"too little usable driving to calibrate: {data.distance_m:.0f} m in {segment_s:g} s "
            f"stretches of steady speed (at least {min_distance_m:g} m needed; the drive covers "
            f"{moving:.0f} m while moving)"
        )
    return data
