"""Streaming counterparts of :mod:`road_id.signals`: samples in (any timing), grid samples out.

:class:`ImuStreamConverter` does what :func:`road_id.signals.from_imu` does (mounting rotation,
resampler, Savitzky-Golay rate derivative, lever arm) chunk by chunk, and
:class:`BodyStreamConverter` what :func:`road_id.signals.from_body` does; with the same nominal
input rate every emitted sample equals the whole-record conversion. :class:`StreamingImuConverter`
keeps the node's former interface. :class:`RateProbe` measures a live stream's rate from its
stamps, so that the converters take the sensor's own clock, not a configured number.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import signal

from road_id.gap_report import GapReport
from road_id.model.imu import GRAVITY_MPS2
from road_id.model.vehicle import ImuPose
from road_id.resampling import Resampled, StreamingResampler, grid_rate_hz
from road_id.series import stamp_period_s
from road_id.signals import SG_ORDER, ImuChannels, _imu_layout, _sg_window, centroid_vertical_acc


@dataclass
class MeasurementChunk:
    """Newly final grid samples of a stream: the fields of :class:`Measurements` for them."""

    time_s: np.ndarray
    speed_mps: np.ndarray
    body_acc: np.ndarray
    valid: np.ndarray
    imu: ImuChannels | None
    gaps: GapReport

    def __len__(self) -> int:
        return self.time_s.size


RATE_WINDOW_S = 2.0  # stamps a live stream's rate is measured over (s)
RATE_MIN_INTERVALS = 32  # ... and at least this many intervals
RATE_TOLERANCE = 0.05  # largest relative difference from the configured rate that is accepted


class RateProbe:
    """A live stream's sample rate (Hz), measured over its first stamps.

    :meth:`push` stamps (s, increasing) until they span ``window_s`` and ``min_intervals``; it
    then returns ``1 / stamp_period_s`` of them (as offline over a whole record) and keeps
    returning that until :meth:`reset`.
    """

    def __init__(
        self, window_s: float = RATE_WINDOW_S, min_intervals: int = RATE_MIN_INTERVALS
    ) -> None:
        self.window_s, self.min_intervals = float(window_s), int(min_intervals)
        self.reset()

    def reset(self) -> None:
        """Forget the stamps and the rate (a new record)."""
        self._stamps: list[np.ndarray] = []
        self._n = 0
        self.rate_hz: float | None = None

    def push(self, time_s: np.ndarray) -> float | None:
        """Add stamps; return the measured rate (Hz) once there are enough, else None."""
        if self.rate_hz is not None:
            return self.rate_hz
        t = np.asarray(time_s, dtype=float).ravel()
        t = t[np.isfinite(t)]
        if t.size:
            self._stamps.append(t)
            self._n += t.size
        if self._n <= self.min_intervals:
            return None
        t = np.concatenate(self._stamps)
        self._stamps = [t]
        if t[-1] - t[0] < self.window_s:
            return None
        self.rate_hz = 1.0 / stamp_period_s(t)
        self._stamps = []
        return self.rate_hz


def rate_mismatch(measured_hz: float, configured_hz: float) -> str | None:
    """Why a measured input rate cannot stand in for the configured one, or None if it can.

    It can when it is within ``RATE_TOLERANCE`` and falls on the same grid (and the same share
    of it): the identifier was built, and a learned one trained, for the configured rate.
    """
    grid_m, grid_c = grid_rate_hz(measured_hz), grid_rate_hz(configured_hz)
    step_m = max(1, round(grid_m / measured_hz))
    step_c = max(1, round(grid_c / configured_hz))
    off = measured_hz / configured_hz - 1.0
    if abs(off) <= RATE_TOLERANCE and grid_m == grid_c and step_m == step_c:
        return None
    return (
        f"the input arrives at {measured_hz:.1f} Hz (measured from its stamps), "
        f"{100 * off:+.1f} % off input_rate_hz = {configured_hz:g} Hz; set input_rate_hz to "
        "the sensor's rate"
    )


class RateGate:
    """A live record's rate, measured before its samples go on (:class:`RateProbe`).

    :meth:`push` holds a record's first blocks until the rate is measured, then returns them
    (and every later block at once). A rate that cannot stand in for ``configured_hz``
    (:func:`rate_mismatch`) refuses the record: ``fault`` says why, nothing is returned, and
    its samples are counted in ``n_refused`` (never reset) until :meth:`reset`.
    """

    def __init__(self, configured_hz: float) -> None:
        self.configured_hz = float(configured_hz)
        self.probe = RateProbe()
        self.n_refused = 0
        self.reset()

    def reset(self) -> None:
        """Start a new record: its rate is measured again (a refused one is retried)."""
        self.probe.reset()
        self.rate_hz: float | None = None
        self.fault = ""
        self._held: list[tuple[int, object]] = []

    def push(self, time_s: np.ndarray, block: object) -> list:
        """Add a block of samples stamped ``time_s`` (s); return the blocks to process now."""
        n = int(np.asarray(time_s).size)
        if self.fault:
            self.n_refused += n
            return []
        if self.rate_hz is not None:
            return [block]
        self._held.append((n, block))
        rate = self.probe.push(time_s)
        if rate is None:
            return []
        held, self._held = self._held, []
        self.fault = rate_mismatch(rate, self.configured_hz) or ""
        if self.fault:
            self.n_refused += sum(k for k, _ in held)
            return []
        self.rate_hz = rate
        return [b for _, b in held]


class ImuStreamConverter:
    """:func:`from_imu` sample by sample: IMU samples in (any timing), grid samples out.

    The same rotation, resampler, Savitzky-Golay derivative and lever-arm terms as offline, so
    every emitted sample equals the whole-record conversion (same nominal rate), from the
    record's first grid point on (the first half derivative window is invalid, as offline).
    Latency: the resampler's kernel half-width plus half the derivative window.
    """

    def __init__(
        self,
        input_rate_hz: float,
        *,
        pose: ImuPose = ImuPose(),
        use_roll: bool = False,
        gravity_mps2: float = GRAVITY_MPS2,
        force_measured: tuple[bool, bool, bool] = (True, True, True),
        gyro_measured: tuple[bool, bool, bool] = (True, True, True),
    ) -> None:
        nan = np.full((1, 3), np.nan)
        force = np.where(np.array(force_measured)[None, :], 0.0, nan)
        gyro = np.where(np.array(gyro_measured)[None, :], 0.0, nan)
        self.layout = _imu_layout(pose, force, gyro, use_roll)
        self.pose, self.use_roll, self.gravity = pose, use_roll, gravity_mps2
        self.resampler = StreamingResampler(input_rate_hz, 6, 1, what="IMU")
        self.rate_hz = self.resampler.rate_hz
        self.window = _sg_window(self.rate_hz)
        self.half = self.window // 2
        self._coeffs = signal.savgol_coeffs(
            self.window, SG_ORDER, deriv=1, delta=1.0 / self.rate_hz, use="dot"
        )
        self.reset()

    @property
    def gaps(self) -> GapReport:
        """Gaps bridged or refused in the input so far."""
        return self.resampler.gaps

    @property
    def latency_s(self) -> float:
        """Least delay (s) from a grid time to its emission, derivative window included."""
        return self.resampler.latency_s + self.half / self.rate_hz

    def reset(self) -> None:
        """Forget all input (a new record)."""
        self.resampler.reset()
        self._grid = np.empty((0, 9))  # time, speed, force (3), gyro (3), valid
        self._started = False  # the record's first grid points were emitted

    def push(
        self,
        time_s: np.ndarray,
        speed_mps: np.ndarray | float,
        specific_force_mps2: np.ndarray,
        gyro_radps: np.ndarray,
    ) -> MeasurementChunk:
        """Sensor-frame samples (n, 3) each; returns the grid samples now complete."""
        t = np.asarray(time_s, dtype=float).ravel()
        u = np.broadcast_to(np.asarray(speed_mps, dtype=float), t.shape)
        force = np.asarray(specific_force_mps2, dtype=float).reshape(t.size, 3)
        gyro = np.asarray(gyro_radps, dtype=float).reshape(t.size, 3)
        lay = self.layout
        ok = (
            np.isfinite(u)
            & np.all(np.isfinite(force[:, lay.sensor_force]), axis=1)
            & np.all(np.isfinite(gyro[:, lay.sensor_gyro]), axis=1)
        )
        chans = np.column_stack(
            [
                np.nan_to_num(lay.to_body(force, lay.sensor_force, lay.force_body)),
                np.nan_to_num(lay.to_body(gyro, lay.sensor_gyro, lay.gyro_body)),
            ]
        )
        r = self.resampler.push(t, chans, u[:, None], ok)
        return self._derive(r)

    def _derive(self, r: Resampled) -> MeasurementChunk:
        new = np.column_stack([r.time_s, r.held[:, 0], r.values, r.valid.astype(float)])
        buf = np.vstack([self._grid, new])
        n_out = buf.shape[0] - self.window + 1
        if n_out <= 0:
            self._grid = buf
            return self._chunk(np.empty((0, 9)), np.empty((0, 2)), np.empty(0, dtype=bool), r.gaps)
        windows = np.lib.stride_tricks.sliding_window_view(
            buf[:, 5:7], self.window, axis=0
        )  # (n_out, 2, W)
        alpha = windows @ self._coeffs
        valid_win = np.lib.stride_tricks.sliding_window_view(buf[:, 8] > 0.5, self.window).all(
            axis=1
        )
        centre = buf[self.half : self.half + n_out]
        self._grid = buf[n_out:]
        if not self._started:
            # The record's first grid points have no complete derivative window: emitted as
            # invalid, as from_imu keeps them, so the grid (and distance) starts where it does.
            self._started = True
            centre = np.vstack([buf[: self.half], centre])
            alpha = np.vstack([np.full((self.half, 2), np.nan), alpha])
            valid_win = np.concatenate([np.zeros(self.half, dtype=bool), valid_win])
        return self._chunk(centre, alpha, valid_win, r.gaps)

    def _chunk(
        self, centre: np.ndarray, alpha: np.ndarray, valid: np.ndarray, gaps: GapReport
    ) -> MeasurementChunk:
        lay = self.layout
        force = np.where(lay.force_body[None, :], centre[:, 2:5], np.nan)
        gyro = np.where(lay.gyro_body[None, :], centre[:, 5:8], np.nan)
        if not lay.gyro_body[0]:
            alpha = alpha.copy()
            alpha[:, 0] = np.nan
        az = centroid_vertical_acc(
            force[:, 2], gyro, alpha, np.asarray(self.pose.position_m), self.gravity
        )
        roll = alpha[:, 0] if self.use_roll else np.full(az.size, np.nan)
        acc = np.column_stack([az, roll, alpha[:, 1]])
        imu = (
            ImuChannels(force, gyro, np.asarray(self.pose.position_m, dtype=float))
            if az.size
            else None
        )
        return MeasurementChunk(centre[:, 0], centre[:, 1], acc, valid, imu, gaps)


class BodyStreamConverter:
    """:func:`from_body` sample by sample (the node's ``accel`` input): any timing in, grid out."""

    def __init__(self, input_rate_hz: float, *, use_roll: bool = False) -> None:
        self.use_roll = use_roll
        self.resampler = StreamingResampler(
            input_rate_hz, 3 if use_roll else 2, 1, what="body accelerations"
        )
        self.rate_hz = self.resampler.rate_hz

    @property
    def gaps(self) -> GapReport:
        """Gaps bridged or refused in the input so far."""
        return self.resampler.gaps

    @property
    def latency_s(self) -> float:
        """Least delay (s) from a grid time to its emission."""
        return self.resampler.latency_s

    def reset(self) -> None:
        """Forget all input (a new record)."""
        self.resampler.reset()

    def push(
        self, time_s: np.ndarray, speed_mps: np.ndarray | float, body_acc: np.ndarray
    ) -> MeasurementChunk:
        """Add samples of ``[z5'', z6'', z7'']`` (n, 3); return the grid samples now complete."""
        t = np.asarray(time_s, dtype=float).ravel()
        u = np.broadcast_to(np.asarray(speed_mps, dtype=float), t.shape)
        acc = np.asarray(body_acc, dtype=float).reshape(t.size, 3)
        cols = acc[:, [0, 2, 1]] if self.use_roll else acc[:, [0, 2]]
        r = self.resampler.push(t, cols, u[:, None], np.isfinite(u))
        roll = r.values[:, 2] if self.use_roll else np.full(r.time_s.size, np.nan)
        out = np.column_stack([r.values[:, 0], roll, r.values[:, 1]])
        return MeasurementChunk(r.time_s, r.held[:, 0], out, r.valid, None, r.gaps)


class StreamingImuConverter:
    """The node's former interface over :class:`ImuStreamConverter` (IMU at the centroid, level).

    ``push(t, speed, fz, gyro_x, gyro_y) -> (t, speed, body_acc)`` on the grid, invalid rows NaN.
    """

    def __init__(
        self, rate_hz: float, gravity_mps2: float = GRAVITY_MPS2, pose: ImuPose = ImuPose()
    ) -> None:
        self._conv = ImuStreamConverter(
            rate_hz,
            pose=pose,
            use_roll=True,
            gravity_mps2=gravity_mps2,
            force_measured=(False, False, True),
            gyro_measured=(True, True, False),
        )
        self.rate_hz = self._conv.rate_hz

    def reset(self) -> None:
        """Forget all input (a new record)."""
        self._conv.reset()

    def push(
        self,
        time_s: np.ndarray,
        speed_mps: np.ndarray,
        fz: np.ndarray,
        gyro_x: np.ndarray,
        gyro_y: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Add samples; return ``(t, speed, body_acc)`` on the grid, invalid rows NaN."""
        t = np.asarray(time_s, dtype=float).ravel()
        nan = np.full(t.size, np.nan)
        force = np.column_stack([nan, nan, fz])
        gyro = np.column_stack([gyro_x, gyro_y, nan])
        chunk = self._conv.push(t, speed_mps, force, gyro)
        body = np.where(chunk.valid[:, None], chunk.body_acc, np.nan)
        return chunk.time_s, chunk.speed_mps, body
