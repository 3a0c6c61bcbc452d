"""The learned identifiers as :class:`~road_id.identification.protocol.Identifier`s.

A :class:`LearnedIdentifier` applies a :class:`~road_id.identification.training.TrainedModel`
(any estimator of :mod:`road_id.identification.estimators`) to a whole record or, through
:class:`LearnedStream`, to a sliding buffer of samples. The buffer keeps enough past
(:data:`PAST_CONTEXT_S`) that every emitted value equals the whole-record estimate up to
rounding; the latency is the estimator's look-ahead.
"""

from __future__ import annotations

import numpy as np

from road_id.errors import UserError
from road_id.identification import dataset
from road_id.identification.estimators import SCALE_WINDOW_S
from road_id.identification.features import decimation_ratio
from road_id.identification.profile import DEFAULT_OUTPUT_DX_M, ProfileEstimate, samples_to_grid
from road_id.identification.training import TrainedModel
from road_id.resampling import grid_rate_hz
from road_id.signals import ImuChannels, Measurements

PAST_CONTEXT_S = SCALE_WINDOW_S + 2.5


class LearnedIdentifier:
    """A trained model applied to measurements (the :class:`Identifier` protocol)."""

    def __init__(self, model: TrainedModel) -> None:
        self.model = model
        self.name = model.method
        self.band_m = model.spec.band_m
        self.use_roll = model.config.use_roll

    @property
    def tracks_separable(self) -> bool:
        """True when the model uses roll and its estimator separates the tracks."""
        return self.use_roll and type(self.model.estimator).separates_tracks

    def estimate(self, m: Measurements, dx_m: float = DEFAULT_OUTPUT_DX_M) -> ProfileEstimate:
        """Run the model over a whole record."""
        if self.use_roll and not m.has_roll:
            raise UserError(
                "this model needs roll (roll_acc_radps2 or gyro_x_radps) and the input has none"
            )
        prepared = dataset.prepare(m, self.model.config.rate_hz, None, self.band_m)
        est = self.model.estimator.predict(prepared.dec)
        return samples_to_grid(
            prepared.distance_m,
            prepared.dec.time_s,
            est,
            self.name,
            separable=self.tracks_separable,
            dx_m=dx_m,
        )

    def stream(self, input_rate_hz: float, dx_m: float, update_s: float) -> "LearnedStream":
        """Return a :class:`LearnedStream` for this model."""
        return LearnedStream(self, input_rate_hz, dx_m, update_s)

    def arrays(self) -> dict[str, np.ndarray]:
        """Return the estimator's fitted arrays (for the model file)."""
        return self.model.estimator.to_arrays()


class LearnedStream:
    """Sliding-buffer identification of a :class:`LearnedIdentifier`.

    Every ``update_s`` of new data, the buffer is identified and the grid points whose window now
    lies wholly inside it are emitted.
    """

    def __init__(
        self, identifier: LearnedIdentifier, input_rate_hz: float, dx_m: float, update_s: float
    ) -> None:
        self.identifier = identifier
        config = identifier.model.config
        self.dx_m = dx_m
        self.update_s = update_s
        # Samples arrive on the resampler's grid (signals' streaming converters): 200 Hz multiples.
        grid = grid_rate_hz(input_rate_hz)
        self._ratio = decimation_ratio(grid, config.rate_hz)
        self.lookahead_s = config.lookahead_s(grid) + 1.0 / config.rate_hz
        # The trailing scale of the projected GRNN looks back over its window's own past too.
        self.past_context_s = PAST_CONTEXT_S + max(0.0, -config.window_s[0] - 1.5)
        self._out_of_distribution = 0.0
        self.reset()

    @property
    def out_of_distribution(self) -> float:
        """Share of the latest update's estimate outside the training data."""
        return self._out_of_distribution

    def latency_s(self, speed_mps: float) -> float:
        """Return the model's look-ahead (s); it does not depend on the speed."""
        return self.lookahead_s

    def reset(self) -> None:
        """Forget all buffered samples and what was emitted."""
        self._t = np.empty(0)
        self._u = np.empty(0)
        self._a = np.empty((0, 3))
        self._ok = np.empty(0, dtype=bool)
        self._d = np.empty(0)
        self._emitted_to_m = -np.inf
        self._emitted_to_t = -np.inf
        self._next_update_t = -np.inf

    def push(
        self,
        time_s: np.ndarray,
        speed_mps: np.ndarray,
        body_acc: np.ndarray,
        valid: np.ndarray,
        distance_m: np.ndarray,
        imu: ImuChannels | None = None,
    ) -> list[ProfileEstimate]:
        """Buffer the samples; identify once ``update_s`` passed and return new stretches.

        ``imu`` is ignored: the learned models work from the centroid accelerations, as offline.
        """
        self._t = np.concatenate([self._t, time_s])
        self._u = np.concatenate([self._u, speed_mps])
        self._a = np.vstack([self._a, body_acc])
        self._ok = np.concatenate([self._ok, valid])
        self._d = np.concatenate([self._d, distance_m])
        if self._t[-1] < self._next_update_t:
            return []
        self._next_update_t = self._t[-1] + self.update_s
        return self._update()

    def flush(self) -> list[ProfileEstimate]:
        """Identify the buffer now and return what became final."""
        return self._update()

    def _update(self) -> list[ProfileEstimate]:
        if self._t.size < 4:
            return []
        ident = self.identifier
        model = ident.model
        m = Measurements(self._t, self._u, self._a, ident.use_roll, self._ok)
        prepared = dataset.prepare(m, model.config.rate_hz, None, ident.band_m, distance_m=self._d)
        rows = None
        # The costly stage only where new points can come from.
        if type(model.estimator).row_subset:
            rows = np.flatnonzero(
                prepared.dec.time_s >= self._emitted_to_t - 2.0 / model.config.rate_hz
            )
        est = model.estimator.predict(prepared.dec, rows)
        grid = samples_to_grid(
            prepared.distance_m,
            prepared.dec.time_s,
            est,
            ident.name,
            separable=ident.tracks_separable,
            dx_m=self.dx_m,
        )
        # Final points: estimated from a complete window, and past what was already emitted.
        final_t = self._t[-1] - self.lookahead_s
        keep = (grid.distance_m > self._emitted_to_m + 1e-9) & (grid.time_s <= final_t)
        self._trim()
        if not keep.any():
            return []
        out = grid.subset(keep)
        self._emitted_to_m = float(out.distance_m[-1])
        self._emitted_to_t = float(out.time_s[-1])
        self._out_of_distribution = (
            float(est.out_of_distribution[est.valid].mean()) if est.valid.any() else 0.0
        )
        return [out]

    def _trim(self) -> None:
        """Drop samples older than the past context, at a multiple of the decimation ratio."""
        keep_from = int(
            np.searchsorted(self._t, self._t[-1] - self.past_context_s - self.lookahead_s)
        )
        keep_from -= keep_from % self._ratio
        if keep_from > 0:
            self._t, self._u, self._a = (
                self._t[keep_from:],
                self._u[keep_from:],
                self._a[keep_from:],
            )
            self._ok, self._d = self._ok[keep_from:], self._d[keep_from:]
