"""``grnn-smoother`` as an :class:`~road_id.identification.protocol.Identifier`, offline and live.

Offline it smooths the whole record and corrects the profile
(:class:`~road_id.identification.smoother_grnn.SmootherGRNN`). Live, a
:class:`SmootherGRNNStream` feeds the smoother's stream
(:class:`~road_id.identification.model_based.KalmanStream`) and corrects each point once
:func:`~road_id.identification.smoother_features.lookahead_m` of profile lies beyond it,
keeping :func:`~road_id.identification.smoother_features.history_m` behind it, so what it emits
equals the offline estimate.
"""

from __future__ import annotations

import numpy as np

from road_id.identification.model_based import KalmanIdentifier, KalmanStream
from road_id.identification.profile import DEFAULT_OUTPUT_DX_M, ProfileEstimate
from road_id.identification.smoother_features import history_m, lookahead_m, speed_at
from road_id.identification.smoother_grnn import SmootherGRNN
from road_id.identification.training import TrainedModel
from road_id.identification.tyre_load import TyreLoad
from road_id.model.vehicle import Vehicle
from road_id.signals import ImuChannels, Measurements

SPEED_HISTORY_S = 120.0  # speed samples kept to read the speed at a profile point's time


class SmootherGRNNIdentifier:
    """The smoother and its learned correction for one car (an :class:`Identifier`)."""

    def __init__(self, model: TrainedModel, vehicle: Vehicle) -> None:
        if not isinstance(model.estimator, SmootherGRNN):
            raise TypeError("SmootherGRNNIdentifier needs a grnn-smoother model")
        self.model = model
        self.estimator: SmootherGRNN = model.estimator
        self.vehicle = vehicle
        self.name = model.method
        self.band_m = model.spec.band_m
        self.use_roll = model.config.use_roll
        self.smoother = KalmanIdentifier(vehicle, self.use_roll, self.band_m)
        self.load = TyreLoad(vehicle)
        self.lookahead_m = lookahead_m(vehicle.wheelbase_m)
        self.history_m = history_m(vehicle.wheelbase_m)

    @property
    def tracks_separable(self) -> bool:
        """True with roll: the smoother then estimates each track."""
        return self.use_roll

    def estimate(self, m: Measurements, dx_m: float = DEFAULT_OUTPUT_DX_M) -> ProfileEstimate:
        """Smooth the whole record and correct it."""
        est = self.smoother.estimate(m, dx_m)
        speed = speed_at(est.time_s, m.time_s, m.speed_mps)
        out = self.estimator.correct(est, speed, self.load)
        out.gaps = list(est.gaps)
        return out

    def stream(self, input_rate_hz: float, dx_m: float, update_s: float) -> "SmootherGRNNStream":
        """Return a :class:`SmootherGRNNStream` emitting on a ``dx_m`` (m) grid."""
        return SmootherGRNNStream(self, input_rate_hz, dx_m, update_s)

    def arrays(self) -> dict[str, np.ndarray]:
        """Return the learned stage's arrays (for the model file)."""
        return self.estimator.to_arrays()


class SmootherGRNNStream:
    """The smoother's stream, corrected point by point as the features become complete."""

    def __init__(
        self,
        identifier: SmootherGRNNIdentifier,
        input_rate_hz: float,
        dx_m: float,
        update_s: float,
    ) -> None:
        self.identifier = identifier
        self.dx_m = dx_m
        self._smoother: KalmanStream = identifier.smoother.stream(input_rate_hz, dx_m, update_s)
        self._out_of_distribution = 0.0
        self._lift_off = 0.0
        self.reset()

    @property
    def out_of_distribution(self) -> float:
        """Share of the latest emitted stretch outside the training data."""
        return self._out_of_distribution

    @property
    def lift_off(self) -> float:
        """Share of the latest emitted stretch where a tyre was probably in the air."""
        return self._lift_off

    def latency_s(self, speed_mps: float) -> float:
        """Return the smoother's latency plus the look-ahead of the features (s)."""
        u = speed_mps if speed_mps > 0 else 80 / 3.6
        return self._smoother.latency_s(u) + self.identifier.lookahead_m / u

    def reset(self) -> None:
        """Forget the smoother, the buffered profile and the speed history."""
        self._smoother.reset()
        self._buffer: ProfileEstimate | None = None
        self._emitted_to_m = -np.inf
        self._t = np.empty(0)
        self._u = np.empty(0)

    def push(
        self,
        time_s: np.ndarray,
        speed_mps: np.ndarray,
        body_acc: np.ndarray,
        valid: np.ndarray,
        distance_m: np.ndarray,
        imu: ImuChannels | None = None,
    ) -> list[ProfileEstimate]:
        """Smooth the samples; return the corrected points whose features became complete."""
        self._t = np.concatenate([self._t, np.asarray(time_s, dtype=float)])
        self._u = np.concatenate([self._u, np.asarray(speed_mps, dtype=float)])
        keep = self._t >= self._t[-1] - SPEED_HISTORY_S
        self._t, self._u = self._t[keep], self._u[keep]
        new = self._smoother.push(time_s, speed_mps, body_acc, valid, distance_m, imu)
        for part in new:
            self._buffer = (
                part if self._buffer is None else ProfileEstimate.concatenate([self._buffer, part])
            )
        return self._emit(final=False)

    def flush(self) -> list[ProfileEstimate]:
        """End of the record: take the smoother's last stretch, correct the buffer to its end."""
        for part in self._smoother.flush():
            self._buffer = (
                part if self._buffer is None else ProfileEstimate.concatenate([self._buffer, part])
            )
        return self._emit(final=True)

    def _emit(self, final: bool) -> list[ProfileEstimate]:
        buf = self._buffer
        if buf is None or len(buf) == 0:
            return []
        ident = self.identifier
        limit = np.inf if final else buf.distance_m[-1] - ident.lookahead_m + 1e-9
        ready = (buf.distance_m > self._emitted_to_m + 1e-9) & (buf.distance_m <= limit)
        if not ready.any():
            return []
        # Only the ready points go through the GRNN; their features see the whole buffer.
        speed = speed_at(buf.time_s, self._t, self._u)
        emitted = ident.estimator.correct(buf, speed, ident.load, ready)
        # Keep the history the trailing scale needs behind the first point not yet emitted.
        behind = emitted.distance_m[-1] - ident.history_m - self.dx_m
        cut = int(np.searchsorted(buf.distance_m, behind))
        self._buffer = buf.subset(np.arange(len(buf)) >= cut)
        self._emitted_to_m = float(emitted.distance_m[-1])
        self._out_of_distribution = emitted.out_of_distribution_fraction
        self._lift_off = emitted.lift_off_fraction
        return [emitted]
