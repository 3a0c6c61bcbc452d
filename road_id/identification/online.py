"""Online identification: samples in, newly identified stretches of road out (no ROS here).

:class:`OnlineIdentifier` keeps a sliding buffer of measurements and, every ``update_s`` of new
data, runs the offline identifier on the buffer and emits the grid points that became final:
those whose window (and filters) now lie wholly inside the buffer. The buffer keeps enough past
(``PAST_CONTEXT_S``) that every emitted value equals the whole-record offline estimate (up to
rounding); the latency is the identifier's look-ahead.

For the model-based smoother, its fixed-lag output (raw elevation) is band-limited on a sliding
distance buffer with the same zero-phase filter as offline, and points are final once
``KALMAN_BAND_MARGIN_M`` of road lies beyond them.
"""
from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np

from road_id.identification import dataset
from road_id.identification.features import decimation_ratio
from road_id.resampling import grid_rate_hz
from road_id.identification.identify import DEFAULT_OUTPUT_DX_M, ProfileEstimate, band_limit_raw, samples_to_grid
from road_id.identification.estimators import SCALE_WINDOW_S
from road_id.identification.targets import DEFAULT_BAND_M
from road_id.identification.training import TrainedModel
from road_id.signals import Measurements
from road_id.model.vehicle import Vehicle

PAST_CONTEXT_S = SCALE_WINDOW_S + 2.5
KALMAN_BAND_MARGIN_M = 90.0
KALMAN_BUFFER_M = 400.0


@dataclass
class OnlineStats:
    """Counters for diagnostics."""

    samples: int = 0
    invalid: int = 0
    emitted_points: int = 0
    resets: int = 0
    out_of_distribution: float = 0.0
    gaps: list[tuple[float, float]] = field(default_factory=list)


class OnlineIdentifier:
    """Streaming wrapper over a trained identifier (or the model-based smoother with ``model=None``)."""

    def __init__(self, vehicle: Vehicle, model: TrainedModel | None, input_rate_hz: float, *,
                 use_roll: bool = False, dx_m: float = DEFAULT_OUTPUT_DX_M, update_s: float = 0.25) -> None:
        self.vehicle = vehicle
        self.model = model
        self.input_rate_hz = float(input_rate_hz)
        self.use_roll = model.config.use_roll if model is not None else use_roll
        self.dx_m = dx_m
        self.update_s = update_s
        self.method = model.method if model is not None else "kalman"
        self.band_m = model.spec.band_m if model is not None else DEFAULT_BAND_M
        if model is not None:
            # Samples arrive on the resampler's grid (signals.ImuStreamConverter): 200 Hz multiples.
            grid = grid_rate_hz(input_rate_hz)
            self._ratio = decimation_ratio(grid, model.config.rate_hz)
            self.lookahead_s = model.config.lookahead_s(grid) + 1.0 / model.config.rate_hz
            # The trailing scale of the projected GRNN looks back over its window's own past too.
            self.past_context_s = PAST_CONTEXT_S + max(0.0, -model.config.window_s[0] - 1.5)
        else:
            from road_id.identification.kalman import KalmanConfig, KalmanRoadEstimator

            self._kalman = KalmanRoadEstimator(vehicle, KalmanConfig(use_roll=use_roll))
            self._ratio = 1
            self.lookahead_s = 0.0  # speed dependent: see latency_s
            self.past_context_s = PAST_CONTEXT_S
        self.stats = OnlineStats()
        self.reset()

    def reset(self) -> None:
        """Forget the buffer (after a backward time jump or a long gap); distance restarts at 0."""
        self._t = np.empty(0)
        self._u = np.empty(0)
        self._a = np.empty((0, 3))
        self._ok = np.empty(0, dtype=bool)
        self._d = np.empty(0)
        self._emitted_to_m = -np.inf
        self._emitted_to_t = -np.inf
        self._next_update_t = -np.inf
        self._distance0 = 0.0
        self._kal_raw = None  # the smoother's raw output still needed by the band-pass
        if self.model is None:
            self._kalman.reset()

    @property
    def latency_s(self) -> float:
        """Time from the front axle passing a point to its estimate being emitted (s)."""
        if self.model is not None:
            return self.lookahead_s
        u = float(self._u[-1]) if self._u.size and self._u[-1] > 0 else 80 / 3.6
        return self._kalman.latency_s(u) + KALMAN_BAND_MARGIN_M / u

    # ------------------------------------------------------------------ input
    def push(self, time_s: np.ndarray, speed_mps: np.ndarray, body_acc: np.ndarray,
             distance_start_m: float | None = None) -> list[ProfileEstimate]:
        """Append samples (time s, speed m/s, [z5'', z6'', z7'']); returns new final stretches (maybe none).

        ``distance_start_m`` places the first sample after a reset on the road (e.g. odometry's
        distance, so published profiles share the odom frame); later distances integrate speed.
        """
        t = np.asarray(time_s, dtype=float).ravel()
        if t.size == 0:
            return []
        u = np.broadcast_to(np.asarray(speed_mps, dtype=float), t.shape).copy()
        a = np.asarray(body_acc, dtype=float).reshape(t.size, 3).copy()
        cols = [0, 1, 2] if self.use_roll else [0, 2]
        ok = np.isfinite(t) & np.isfinite(u) & np.all(np.isfinite(a[:, cols]), axis=1)
        self.stats.samples += t.size
        self.stats.invalid += int((~ok).sum())
        if not self.use_roll:
            a[:, 1] = np.nan
        # Distance by integrating speed across pushes (0 at the first sample after a reset).
        prev_t = self._t[-1] if self._t.size else t[0]
        prev_u = self._u[-1] if self._u.size else u[0]
        if not self._d.size and distance_start_m is not None and np.isfinite(distance_start_m):
            self._distance0 = float(distance_start_m)
        prev_d = self._d[-1] if self._d.size else self._distance0
        tt = np.concatenate([[prev_t], t])
        uu = np.where(np.isfinite(np.concatenate([[prev_u], u])), np.concatenate([[prev_u], u]), 0.0)
        d = prev_d + np.cumsum(0.5 * (uu[1:] + uu[:-1]) * np.diff(tt))
        self._t = np.concatenate([self._t, t])
        self._u = np.concatenate([self._u, u])
        self._a = np.vstack([self._a, a])
        self._ok = np.concatenate([self._ok, ok])
        self._d = np.concatenate([self._d, d])
        if self.model is None:
            return self._push_kalman(t, u, np.where(ok[:, None], a, np.nan), d)
        if self._t[-1] < self._next_update_t:
            return []
        self._next_update_t = self._t[-1] + self.update_s
        return self._update_learned()

    def flush(self) -> list[ProfileEstimate]:
        """Emit what the buffer still holds at the end of a drive (the last look-ahead stays unresolved)."""
        return self._update_learned() if self.model is not None else []

    # ------------------------------------------------------------------ learned
    def _update_learned(self) -> list[ProfileEstimate]:
        if self._t.size < 4:
            return []
        m = Measurements(self._t, self._u, self._a, self.use_roll, self._ok)
        prepared = dataset.prepare(m, self.model.config.rate_hz, None, self.band_m, distance_m=self._d)
        rows = None
        if self.method == "grnn":  # the kernel stage only where new points can come from
            rows = np.flatnonzero(prepared.dec.time_s >= self._emitted_to_t - 2.0 / self.model.config.rate_hz)
        est = self.model.estimator.predict(prepared.dec, rows)
        grid = samples_to_grid(prepared.distance_m, prepared.dec.time_s, est, self.method,
                               separable=self.use_roll and self.method != "grnn-paper", dx_m=self.dx_m)
        # Final points: estimated from a complete window, and past what was already emitted.
        final_t = self._t[-1] - self.lookahead_s
        keep = (grid.distance_m > self._emitted_to_m + 1e-9) & (grid.time_s <= final_t)
        self._trim()
        if not keep.any():
            return []
        out = _subset(grid, keep)
        self._emitted_to_m = float(out.distance_m[-1])
        self._emitted_to_t = float(out.time_s[-1])
        self.stats.emitted_points += len(out)
        self.stats.out_of_distribution = est.out_of_distribution[est.valid].mean() if est.valid.any() else 0.0
        return [out]

    def _trim(self) -> None:
        """Drop samples older than the past context, at a multiple of the decimation ratio."""
        keep_from = np.searchsorted(self._t, self._t[-1] - self.past_context_s - self.lookahead_s)
        keep_from -= keep_from % self._ratio
        if keep_from > 0:
            self._t, self._u, self._a = self._t[keep_from:], self._u[keep_from:], self._a[keep_from:]
            self._ok, self._d = self._ok[keep_from:], self._d[keep_from:]

    # ------------------------------------------------------------------ model-based
    def _push_kalman(self, t, u, a, d) -> list[ProfileEstimate]:
        from road_id.identification.kalman import RoadEstimate

        self._trim_kalman_inputs()
        self._kal_raw = RoadEstimate.concatenate([self._kal_raw, self._kalman.push(t, u, a)])
        buf = self._kal_raw
        if buf is None or buf.distance_m[-1] - buf.distance_m[0] < 2 * KALMAN_BAND_MARGIN_M:
            return []
        # The offline band-limiting on the buffer; points are final once the margin lies beyond them.
        est = band_limit_raw(buf, self.band_m, self.dx_m, self.use_roll)
        final = (est.distance_m > self._emitted_to_m + 1e-9) & (est.distance_m <= buf.distance_m[-1] - KALMAN_BAND_MARGIN_M)
        cut = int(np.searchsorted(buf.distance_m, buf.distance_m[-1] - KALMAN_BUFFER_M))
        self._kal_raw = RoadEstimate(**{f.name: getattr(buf, f.name)[cut:] for f in fields(RoadEstimate)})
        if not final.any():
            return []
        out = _subset(est, final)
        self._emitted_to_m = float(out.distance_m[-1])
        self.stats.emitted_points += len(out)
        return [out]

    def _trim_kalman_inputs(self) -> None:
        cut = max(0, self._t.size - 4)
        self._t, self._u, self._a, self._ok, self._d = (self._t[cut:], self._u[cut:], self._a[cut:],
                                                        self._ok[cut:], self._d[cut:])


def _subset(est: ProfileEstimate, keep: np.ndarray) -> ProfileEstimate:
    return ProfileEstimate(distance_m=est.distance_m[keep], time_s=est.time_s[keep], left_m=est.left_m[keep],
                           right_m=est.right_m[keep], avg_m=est.avg_m[keep], sigma_left_m=est.sigma_left_m[keep],
                           sigma_right_m=est.sigma_right_m[keep], sigma_avg_m=est.sigma_avg_m[keep],
                           method=est.method, tracks_separable=est.tracks_separable,
                           out_of_distribution_fraction=est.out_of_distribution_fraction)
