"""Streaming front end of the model-based road estimator: validation, priors, gaps, decimation.

:class:`KalmanRoadEstimator` takes time-stamped samples (any chunking), fills dropped samples
with missing ones, low-passes and decimates them (:class:`Decimator`), integrates the front
axle's distance and drives the filter/smoother (:class:`RoadKalman`). See
``docs/identifiers/kalman.md``.
"""

from __future__ import annotations

from collections import deque
from dataclasses import replace

import numpy as np

from road_id.errors import ConfigError, UserError
from road_id.identification.kalman.antialias import Decimator, GapBridge
from road_id.identification.kalman.config import (
    AA_CUTOFF_FRACTION,
    BRIDGE_MAX_S,
    BRIDGE_MIN_SAMPLES,
    BRIDGE_STAT_S,
    FILTERED_CUTOFF_FRACTION,
    FILTERED_EMPHASIS,
    FILTERED_MIN_RATE_HZ,
    INIT_SAMPLES,
    KalmanConfig,
    RoadEstimate,
)
from road_id.identification.kalman.distance_smoother import DistanceKalman, steady_cutoff
from road_id.identification.kalman.grid_feed import GridCrossings
from road_id.identification.kalman.measurement import channel_names, estimator_input
from road_id.identification.kalman.priors import estimate_gd_n0, estimate_noise_std
from road_id.identification.kalman.smoother import RoadKalman
from road_id.model.simulation import GRAVITY_MPS2
from road_id.model.vehicle import Vehicle
from road_id.signals import Measurements


class KalmanRoadEstimator:
    """Road elevation under the front axle from the body's motion and the speed.

    The three input channels are the body layout ``[z5'', z6'', z7'']`` or, with
    ``config.imu_position_m``, the IMU layout ``[f_z, p, q]`` (:mod:`.measurement`).

    Offline: :meth:`estimate` on a whole record. Streaming: :meth:`push` chunks (any size) as they
    come, :meth:`finish` at the end of the record, :meth:`reset` before a new one.
    """

    def __init__(self, vehicle: Vehicle, config: KalmanConfig = KalmanConfig()) -> None:
        if not isinstance(config, KalmanConfig):
            raise ConfigError(f"config must be a KalmanConfig, got {type(config).__name__}")
        self.vehicle = vehicle
        self.config = config
        self.last_noise_std: np.ndarray | None = None  # what the last estimate() used
        self.last_gd_n0_m3: float | None = None
        self.reset()

    # ---- streaming
    def reset(self) -> None:
        """Forget everything: the next push starts a new record (distance 0 at its first one)."""
        self._filter: RoadKalman | None = None
        self._decimator: Decimator | None = None
        self._bridge: GapBridge | None = None
        self._crossings: GridCrossings | None = None  # the distance-stepped filter's feed
        self._noise_std: np.ndarray | None = (
            None
            if self.config.noise_std is None
            else np.asarray(self.config.noise_std, dtype=float)
        )
        # Samples buffered before initialisation.
        self._pending: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        self._dt_in: float | None = None
        self._last_time: float | None = None
        self._last_speed = 0.0
        self._distance = 0.0
        self._n_in = 0  # input samples consumed (after gap filling)
        # (step, time, distance, speed ok) of the decimated steps still in the decimator.
        self._queue: deque[tuple[int, float, float, bool]] = deque()
        self.n_missing_samples = 0  # non-finite or filled input samples so far
        self.gd_n0_m3: float | None = None  # the road prior level in use, once known

    @property
    def n_bridged_samples(self) -> int:
        """Missing input samples bridged by interpolation so far (also in n_missing_samples)."""
        return 0 if self._bridge is None else self._bridge.n_bridged

    @property
    def noise_std(self) -> np.ndarray | None:
        """The input-rate noise std in use (given or estimated), None before it is known."""
        return None if self._noise_std is None else self._noise_std.copy()

    def latency_s(self, speed_mps: float) -> float:
        """Return the longest wait (s) from the front axle passing a point to its estimate.

        The estimate is published by :meth:`push`, at a steady ``speed_mps``: a block plus its lag,
        plus the held block's cross-fade (the stream's first ``init_window_s`` come on top once, at
        its start).
        """
        c = self.config
        u = max(float(speed_mps), 1e-9)
        return min(c.lag_m / u, c.lag_s) + 2.0 * min(c.block_m / u, c.block_s)

    @property
    def internal_rate_hz(self) -> float | None:
        """The actual rate (input rate / decimation factor), None before initialisation."""
        return None if self._filter is None else 1.0 / self._filter.dt

    def push(
        self, time_s: np.ndarray, speed_mps: np.ndarray | float, channels: np.ndarray
    ) -> RoadEstimate | None:
        """Feed input samples (n, 3) of the layout; returns the newly final estimates, or None."""
        t, u, acc = self._validate(time_s, speed_mps, channels)
        acc = self._working(acc)
        if not t.size:
            return None
        if self._filter is None:
            if self._pending:  # a jump between chunks (a jump within one is checked at the start)
                t_prev = np.concatenate([p[0] for p in self._pending])
                dt = float(np.median(np.diff(t_prev))) if t_prev.size > 1 else 0.0
                if t[0] - t_prev[-1] > self.config.max_gap_s + dt:
                    raise UserError(
                        f"time_s jumps by {t[0] - t_prev[-1]:.3f} s (more than "
                        f"max_gap_s = {self.config.max_gap_s} s): start a new record "
                        "with reset()"
                    )
            self._pending.append((t, u, acc))
            self._last_time = float(t[-1])
            t_all = np.concatenate([p[0] for p in self._pending])
            if t_all.size < INIT_SAMPLES or (
                self._estimates_priors and t_all[-1] - t_all[0] < self.config.init_window_s
            ):
                return None
            return self._start_pending()
        return self._feed(t, u, acc)

    def finish(self) -> RoadEstimate | None:
        """End of the record: smooth and return everything not yet returned."""
        first = None
        if self._filter is None:
            if not self._pending:
                return None
            if sum(p[0].size for p in self._pending) < 2:
                raise UserError("too few samples to estimate the road (need at least 2)")
            first = self._start_pending()
        tail = None if self._bridge is None else self._drain(*self._bridge.flush())
        last = None if self._crossings is None else self._steps(self._crossings.flush())
        return RoadEstimate.concatenate([first, tail, last, self._filter.finish()])

    # ---- offline
    def estimate(
        self, time_s: np.ndarray, speed_mps: np.ndarray | float, channels: np.ndarray
    ) -> RoadEstimate:
        """Whole-record estimate (fixed-lag smoother; the end is smoothed with the data there is).

        Uses a fresh internal state, so it does not disturb a stream in progress. With
        ``noise_std=None`` the noise, and with ``estimate_gd`` the road level, are estimated from
        the record's first ``init_window_s``, as a stream does (``last_noise_std`` and
        ``last_gd_n0_m3`` then report them): the same record gives the same numbers offline and
        streamed in chunks of any size.
        """
        t, u, acc = self._validate(time_s, speed_mps, channels, fresh=True)
        if t.size < 2:
            raise UserError("too few samples to estimate the road (need at least 2)")
        config = self.config
        given = None if config.noise_std is None else np.asarray(config.noise_std)
        first = self._init_window(t)
        std, gd = self._priors(t[first], u[first], self._working(acc[first]), given)
        config = replace(
            config, noise_std=tuple(float(v) for v in std), gd_n0_m3=gd, estimate_gd=False
        )
        self.last_noise_std, self.last_gd_n0_m3 = std, gd
        worker = KalmanRoadEstimator(self.vehicle, config)
        result = RoadEstimate.concatenate([worker.push(t, u, acc), worker.finish()])
        if result is None:
            raise UserError("the vehicle did not move: no road to estimate")
        return result

    # ---- internals
    @property
    def _estimates_priors(self) -> bool:
        return self.config.noise_std is None or self.config.estimate_gd

    def _init_window(self, t: np.ndarray) -> slice:
        """Return the samples the priors are read from: the record's first ``init_window_s``."""
        if not self._estimates_priors:
            return slice(None)
        return slice(0, int(np.searchsorted(t, t[0] + self.config.init_window_s, side="left")))

    def _validate(self, time_s, speed_mps, channels, fresh: bool = False):
        t = np.atleast_1d(np.asarray(time_s, dtype=float))
        if t.ndim != 1:
            raise UserError(f"time_s must be 1-D, got shape {t.shape}")
        acc = np.asarray(channels, dtype=float)
        if acc.ndim == 1 and acc.size == 3 and t.size == 1:
            acc = acc[None, :]
        if acc.ndim != 2 or acc.shape != (t.size, 3):
            what = (
                ("body_acc", "[z5'', z6'', z7'']")
                if self.config.imu_position_m is None
                else ("the IMU channels", "[f_z, gyro_x, gyro_y]")
            )
            raise UserError(
                f"{what[0]} must have shape ({t.size}, 3) for {what[1]}, got {acc.shape}"
            )
        if np.ndim(speed_mps) == 0:
            u = np.full(t.shape, float(speed_mps))
        else:
            u = np.asarray(speed_mps, dtype=float)
        if u.shape != t.shape:
            raise UserError(f"speed_mps must have shape ({t.size},), got {u.shape}")
        if not np.all(np.isfinite(t)):
            raise UserError("time_s has non-finite values")
        if t.size > 1 and np.any(np.diff(t) <= 0):
            raise UserError("time_s must be strictly increasing")
        last = None if fresh else self._last_time
        if last is not None and t.size and t[0] <= last:
            raise UserError(f"time_s goes back: {t[0]} s after {last} s")
        ok = np.isfinite(u)
        if np.any(u[ok] < 0):
            raise UserError(
                f"speed_mps must be >= 0 (reversing is not modelled), got {u[ok].min()}"
            )
        return t, u, acc

    def _working(self, channels: np.ndarray) -> np.ndarray:
        """Return the channels the model measures.

        In the IMU layout, the vertical one is taken without g.
        """
        if self.config.imu_position_m is None:
            return channels
        out = channels.copy()
        out[:, 0] -= GRAVITY_MPS2
        return out

    def _priors(
        self, t: np.ndarray, u: np.ndarray, acc: np.ndarray, noise_std: np.ndarray | None
    ) -> tuple[np.ndarray, float]:
        """Return the noise std (3,) and the road level to use.

        Each is given, or estimated from these samples.
        """
        dt = float(np.median(np.diff(t)))
        used = np.array([0, 1, 2] if self.config.use_roll else [0, 2])
        if noise_std is None:
            noise_std = estimate_noise_std(acc, 1.0 / dt)
            for j in used:
                if not np.isfinite(noise_std[j]):
                    name = channel_names(self.config.imu_position_m)[j]
                    raise UserError(
                        f"cannot estimate the noise of {name}: too few "
                        "finite samples (give KalmanConfig.noise_std)"
                    )
        noise_std = np.where(np.isfinite(noise_std), noise_std, 0.0)
        gd = self.config.gd_n0_m3
        if self.config.estimate_gd:
            factor, cutoff, _ = self._plan(u, dt)
            if factor == 1:  # the samples themselves, as the time-stepped filter reads them
                cutoff = None
            gd = (
                estimate_gd_n0(
                    self.vehicle,
                    u,
                    acc,
                    1.0 / dt,
                    noise_std,
                    used,
                    cutoff,
                    self.config.imu_position_m,
                    self.config.sensor_lowpass_hz,
                )
                or gd
            )
        return noise_std, gd

    def _plan(self, u: np.ndarray, dt: float) -> tuple[int, float | None, bool]:
        """Return (decimation factor, anti-alias cut-off or None, distance-stepped or not).

        The distance-stepped filter samples the anti-alias output once per grid cell, so its
        cut-off is also held below AA_CUTOFF_FRACTION of the cell rate at the record's slow
        speeds (:func:`.distance_smoother.steady_cutoff`); too slow a record is time-stepped.
        """
        factor = max(1, int(round(1.0 / (dt * self.config.rate_hz))))
        cutoff = AA_CUTOFF_FRACTION / (dt * factor) if factor > 1 else None
        if not self.config.steady_state:
            return factor, cutoff, False
        if cutoff is None:  # not decimated: distance-stepped only behind a filter of its own
            if 1.0 / dt < FILTERED_MIN_RATE_HZ or self.config.sensor_lowpass_hz is not None:
                return factor, None, False
            own = FILTERED_CUTOFF_FRACTION / dt
        else:
            own = cutoff
        slow = steady_cutoff(u, self.config.grid_dx_m)
        if slow is None:
            return factor, cutoff, False
        return factor, min(own, slow), True

    def _start_pending(self) -> RoadEstimate | None:
        t = np.concatenate([p[0] for p in self._pending])
        u = np.concatenate([p[1] for p in self._pending])
        acc = np.concatenate([p[2] for p in self._pending])
        self._pending = []
        dt = float(np.median(np.diff(t)))
        self._dt_in = dt
        factor, cutoff, steady = self._plan(u, dt)
        self._decimator = Decimator(factor, dt, cutoff, 3, every=1 if steady else 0)
        # Short runs of missing samples are bridged before the anti-alias filter (a missing
        # sample would otherwise void the outputs for the filter's whole memory); without
        # decimation a missing sample is simply a skipped measurement.
        self._bridge = None
        if cutoff is not None:
            max_run = max(BRIDGE_MIN_SAMPLES, int(round(BRIDGE_MAX_S / dt)))
            self._bridge = GapBridge(max_run, 3, int(round(BRIDGE_STAT_S / dt)))
        first = self._init_window(t)
        self._noise_std, self.gd_n0_m3 = self._priors(
            t[first], u[first], acc[first], self._noise_std
        )
        config = replace(self.config, gd_n0_m3=self.gd_n0_m3)
        kind = DistanceKalman if steady else RoadKalman
        self._filter = kind(self.vehicle, config, dt * factor, self._noise_std, dt, cutoff)
        self._crossings = None
        if steady:
            emphasis = FILTERED_EMPHASIS if factor == 1 else 0.0
            self._crossings = GridCrossings(config.grid_dx_m, 3, emphasis)
        self._last_time = None
        return self._feed(t, u, acc)

    def _fill_gaps(self, t: np.ndarray, u: np.ndarray, acc: np.ndarray):
        """Insert missing samples where the time step is a multiple of the sampling interval."""
        dt = self._dt_in
        prev = self._last_time
        full_t = t if prev is None else np.concatenate([[prev], t])
        steps = np.diff(full_t)
        if steps.size and np.max(steps) > self.config.max_gap_s + dt:
            raise UserError(
                f"time_s jumps by {np.max(steps):.3f} s (more than max_gap_s = "
                f"{self.config.max_gap_s} s): start a new record with reset()"
            )
        count = np.maximum(1, np.rint(steps / dt).astype(int))
        if not steps.size or np.all(count == 1):
            return t, u, acc
        out_t, out_u, out_acc = [], [], []
        shift = 0 if prev is None else 1
        if prev is None:
            out_t.append(t[:1]), out_u.append(u[:1]), out_acc.append(acc[:1])
        for i, c in enumerate(count):
            j = i + 1 - shift  # index into t of the sample this interval ends at
            if c > 1:
                fill = full_t[i] + dt * np.arange(1, c)
                fill = fill[fill < t[j] - 0.5 * dt]
                out_t.append(fill)
                out_u.append(np.full(fill.size, np.nan))
                out_acc.append(np.full((fill.size, 3), np.nan))
            out_t.append(t[j : j + 1]), out_u.append(u[j : j + 1]), out_acc.append(acc[j : j + 1])
        return np.concatenate(out_t), np.concatenate(out_u), np.concatenate(out_acc)

    def _feed(self, t: np.ndarray, u: np.ndarray, acc: np.ndarray) -> RoadEstimate | None:
        t, u, acc = self._fill_gaps(t, u, acc)
        speed_ok = np.isfinite(u)
        u = u.copy()
        for i in np.flatnonzero(~speed_ok):  # hold the last valid speed across a missing one
            u[i] = u[i - 1] if i > 0 else self._last_speed
        acc = acc.copy()
        if not self.config.use_roll:
            acc[:, 1] = 0.0  # unused channel: its NaNs must not count as missing data
        self.n_missing_samples += int(np.count_nonzero(~np.isfinite(acc).all(axis=1) | ~speed_ok))
        # Front-axle distance by the trapezoidal rule (as the simulator integrates it).
        prev_t = self._last_time if self._last_time is not None else t[0]
        prev_u = self._last_speed if self._last_time is not None else u[0]
        tt = np.concatenate([[prev_t], t])
        uu = np.concatenate([[prev_u], u])
        # Summed in one running sequence across chunks, so any chunking gives the same bits.
        increments = 0.5 * (uu[1:] + uu[:-1]) * np.diff(tt)
        dist = np.cumsum(np.concatenate([[self._distance], increments]))[1:]
        factor = self._decimator.factor
        index = self._n_in + np.arange(t.size)
        early = None
        if self._crossings is not None:  # distance steps: every sample's time and distance
            early = self._steps(self._crossings.timeline(t, dist, speed_ok))
            index = index[:0]
        for i in np.flatnonzero(index % factor == 0):  # an unknown speed skips the update
            self._queue.append(
                (int(index[i] // factor), float(t[i]), float(dist[i]), bool(speed_ok[i]))
            )
        self._n_in += t.size
        self._distance = float(dist[-1])
        self._last_time = float(t[-1])
        self._last_speed = float(u[-1])
        if self._bridge is None:
            return RoadEstimate.concatenate([early, self._drain(acc, None)])
        return RoadEstimate.concatenate([early, self._drain(*self._bridge.push(acc))])

    def _drain(self, rows: np.ndarray, fill_var: np.ndarray | None) -> RoadEstimate | None:
        """Decimate input rows and run the filter over the steps that completes."""
        if not rows.shape[0]:
            return None
        steps, values, valid, extra = self._decimator.push(rows, fill_var)
        if self._crossings is not None:
            return self._steps(self._crossings.values(values, valid, extra))
        parts = []
        for i, (step, y, ok) in enumerate(zip(steps, values, valid)):
            number, time_s, distance, speed_good = self._queue.popleft()
            assert number == step
            valid = ok if speed_good else np.zeros(3, bool)
            parts.append(
                self._filter.step(time_s, distance, y, valid, None if extra is None else extra[i])
            )
        return RoadEstimate.concatenate(parts)

    def _steps(self, steps) -> RoadEstimate | None:
        """Run the distance-stepped filter over the grid steps the feed completed."""
        if steps is None:
            return None
        return self._filter.steps(*steps)


def estimate_road(
    vehicle: Vehicle, m: Measurements, use_roll: bool, config: KalmanConfig = KalmanConfig()
) -> RoadEstimate:
    """Estimate the road over a whole record from :class:`Measurements`.

    Uses the IMU's own channels when it has them (:func:`.measurement.estimator_input`), else the
    body accelerations.
    """
    channels, config, average_only = estimator_input(m, use_roll, config)
    raw = KalmanRoadEstimator(vehicle, config).estimate(m.time_s, m.speed_mps, channels)
    return raw.average_only() if average_only else raw
