"""Identification that calibrates the car while it identifies, and hands over to the fitted car.

:class:`CalibratingStream` is a :class:`~road_id.identification.protocol.ProfileStream`. Every
chunk goes to an :class:`~road_id.calibration.online.OnlineCalibrator` and to the stream of the
identifier of the car in use (the book car at first). When a refit has converged and the car in
use lies outside one of its 95 % intervals, the identifier of the fitted car is built
(:func:`identifier_on_car`: the same learned stage, the smoother of the fitted car) and its
stream started beside the old one at the current distance. Handover (docs/calibration.md
section 7): ``H`` = the new stream's first distance + ``handover_m``, on the output grid; the old
stream publishes up to ``H``, the new one after ``H``, its output held until the old one has
reached ``H``, and the old stream is then dropped. Both see the same samples, so each grid point
is published once, from a stream that has seen the road under it, and nothing is made up across a
gap. ``handover_m`` covers the new stream's start-up: its smoother's transient and the band-pass
edge at the start of its buffer.

A standstill reset of the calibrator (the load may have changed) keeps the car in use until a
new fit converges; that fit switches only if it differs from the car in use beyond its intervals.
Pure numpy; no ROS.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from road_id.calibration.errors import CalibrationError, NotConverged
from road_id.calibration.fit import Calibration, calibrate
from road_id.calibration.online import OnlineCalibrator, OnlineStatus
from road_id.errors import UserError
from road_id.identification.model_based import KalmanIdentifier
from road_id.identification.profile import DEFAULT_OUTPUT_DX_M, ProfileEstimate
from road_id.identification.protocol import Identifier, ProfileStream
from road_id.identification.smoother_identifier import SmootherGRNNIdentifier
from road_id.model.vehicle import Vehicle
from road_id.resampling import grid_rate_hz
from road_id.signals import ImuChannels, Measurements

HANDOVER_M = 150.0  # the new stream's start-up, measured in test_calibrating_stream.py
FOLLOW_THE_CAR = ("kalman", "grnn-smoother")  # the registry's methods with a model of the car


def identifier_on_car(identifier: Identifier, vehicle: Vehicle) -> Identifier:
    """Return ``identifier`` for another car: its model-based part rebuilt on ``vehicle``.

    ``kalman`` is the car's smoother; ``grnn-smoother`` keeps its learned stage (trained on the
    book car's smoother output) on the fitted car's smoother, measured as good as a stage trained
    for the fitted car (docs/calibration.md section 7). A learned identifier without a model of
    the car (``grnn``, ``ridge``, ...) would have to be retrained: refused.
    """
    if isinstance(identifier, SmootherGRNNIdentifier):
        return SmootherGRNNIdentifier(identifier.model, vehicle)
    if isinstance(identifier, KalmanIdentifier):
        return KalmanIdentifier(vehicle, identifier.use_roll, identifier.band_m)
    raise UserError(
        f"online calibration needs an identifier with a model of the car (kalman, "
        f"grnn-smoother); {identifier.name} is learned end to end and cannot follow the car"
    )


def differs(cal: Calibration, scales: dict[str, float]) -> bool:
    """Whether a car with ``scales`` (1 = book, per parameter) lies outside a 95 % interval."""
    return any(not e.low <= scales.get(e.parameter.name, 1.0) <= e.high for e in cal.estimates)


class CalibratingStream:
    """Identify with the car in use, calibrate beside it, switch cars with a clean handover."""

    def __init__(
        self,
        identifier: "CalibratingIdentifier",
        input_rate_hz: float,
        dx_m: float,
        update_s: float,
    ) -> None:
        self.owner = identifier
        # The samples arrive on the resampler's grid for a stream at input_rate_hz.
        self.calibrator = identifier.make_calibrator(grid_rate_hz(input_rate_hz))
        self.input_rate_hz, self.dx_m, self._update_s = float(input_rate_hz), dx_m, update_s
        self.scales: dict[str, float] = {}  # the car in use, relative to the book (empty: book)
        self.car: Vehicle = identifier.book
        self.switches = 0
        self.handovers_m: list[float] = []  # distance of each completed handover (m)
        self._current: ProfileStream = identifier.base.stream(input_rate_hz, dx_m, update_s)
        self._next: ProfileStream | None = None
        self._next_scales: dict[str, float] = {}
        self._next_car: Vehicle | None = None
        self._handover_m: float | None = np.inf  # None: set by the new stream's first sample
        self._held: list[ProfileEstimate] = []
        self._old_done = False
        self._emitted_to_m = -np.inf

    # ------------------------------------------------------------------ protocol
    @property
    def out_of_distribution(self) -> float:
        """The share reported by the stream in use."""
        return self._current.out_of_distribution

    @property
    def update_s(self) -> float:
        """Update period of the streams that use one (s)."""
        return self._update_s

    @update_s.setter
    def update_s(self, value: float) -> None:
        self._update_s = float(value)
        for stream in (self._current, self._next):
            if stream is not None and hasattr(stream, "update_s"):
                stream.update_s = self._update_s

    @property
    def status(self) -> OnlineStatus:
        """The calibrator's status."""
        return self.calibrator.status

    @property
    def in_handover(self) -> bool:
        """Whether two streams run (the new car's output not yet published)."""
        return self._next is not None

    def latency_s(self, speed_mps: float) -> float:
        """Latency of the stream in use (s); the new car's stream has the same."""
        return self._current.latency_s(speed_mps)

    def reset(self) -> None:
        """Forget the buffered samples; a handover under way completes at once (no old road).

        Distances may start again anywhere (the caller's frame after a reset), as for any stream.
        """
        if self._next is not None:
            self._adopt_next()
        self._current.reset()
        self.calibrator.drop_partial()
        self._emitted_to_m = -np.inf

    def push(
        self,
        time_s: np.ndarray,
        speed_mps: np.ndarray,
        body_acc: np.ndarray,
        valid: np.ndarray,
        distance_m: np.ndarray,
        imu: ImuChannels | None = None,
    ) -> list[ProfileEstimate]:
        """Calibrate on the samples, maybe start a switch, identify; return new final stretches."""
        status = self.calibrator.push(time_s, speed_mps, body_acc, valid, imu=imu)
        d = np.asarray(distance_m, dtype=float)
        if self._next is None and status.converged and differs(status.calibration, self.scales):
            cal = status.calibration
            self.switch_to(cal.fitted, {e.parameter.name: e.scale for e in cal.estimates})
        if self._next is not None and self._handover_m is None and d.size:
            handover = (float(d[0]) + self.owner.handover_m) / self.dx_m
            self._handover_m = float(np.ceil(handover)) * self.dx_m
        args = (time_s, speed_mps, body_acc, valid, distance_m, imu)
        old = self._current.push(*args)
        if self._next is None:
            return self._once(old)
        out = self._from_old(old)
        self._held.extend(self._next.push(*args))
        if self._old_done:
            out += self._release()
        return out

    def flush(self) -> list[ProfileEstimate]:
        """Emit what the streams can still resolve; a pending handover then completes."""
        if self._next is None:
            return self._once(self._current.flush())
        out = self._from_old(self._current.flush())
        self._held.extend(self._next.flush())
        return out + self._release()

    # ------------------------------------------------------------------ handover
    def switch_to(self, car: Vehicle, scales: dict[str, float]) -> None:
        """Start identifying on ``car`` (``scales``: per parameter, 1 = book) from the next push.

        The handover distance is set by the first sample the new stream sees.
        """
        if self._next is not None:
            raise RuntimeError("a handover is already under way")
        self._next_car, self._next_scales = car, dict(scales)
        identifier = identifier_on_car(self.owner.base, car)
        self._next = identifier.stream(self.input_rate_hz, self.dx_m, self._update_s)
        self._handover_m = None
        self._old_done = False
        self._held = []

    def _from_old(self, parts: list[ProfileEstimate]) -> list[ProfileEstimate]:
        """Return the old stream's points up to the handover distance; note when it reaches it."""
        out = []
        handover = np.inf if self._handover_m is None else self._handover_m
        for part in parts:
            if len(part) and part.distance_m[-1] >= handover - 1e-9:
                self._old_done = True
            out.append(part.subset(part.distance_m <= handover + 1e-9))
        return self._once(out)

    def _release(self) -> list[ProfileEstimate]:
        """Return the new stream's held points after the handover; the new stream takes over."""
        handover = np.inf if self._handover_m is None else self._handover_m
        held = [p.subset(p.distance_m > handover + 1e-9) for p in self._held]
        self._adopt_next()
        return self._once(held)

    def _adopt_next(self) -> None:
        if self._handover_m is not None:
            self.handovers_m.append(self._handover_m)
        self._current, self._next = self._next, None
        self.car, self.scales = self._next_car, self._next_scales
        self._held, self._handover_m = [], np.inf
        self.switches += 1

    def _once(self, parts: list[ProfileEstimate]) -> list[ProfileEstimate]:
        """Drop empty parts and any point at or before one already emitted (never twice)."""
        out = []
        for part in parts:
            part = part.subset(part.distance_m > self._emitted_to_m + 1e-9)
            if len(part):
                out.append(part)
                self._emitted_to_m = float(part.distance_m[-1])
        return out


class CalibratingIdentifier:
    """An identifier that calibrates the car while it identifies (an :class:`Identifier`).

    ``base`` is the identifier of the book car; ``calibrator`` makes the
    :class:`OnlineCalibrator` of a stream (its rate in Hz as argument).
    """

    def __init__(
        self,
        base: Identifier,
        book: Vehicle,
        calibrator: Callable[[float], OnlineCalibrator] | None = None,
        handover_m: float = HANDOVER_M,
    ) -> None:
        identifier_on_car(base, book)  # refuses an identifier that cannot follow the car
        self.base, self.book = base, book
        self.name = base.name
        self.band_m = base.band_m
        self.use_roll = base.use_roll
        self.handover_m = float(handover_m)
        self.make_calibrator = calibrator or (
            lambda rate_hz: OnlineCalibrator(book, rate_hz, use_roll=self.use_roll)
        )

    @property
    def tracks_separable(self) -> bool:
        """As the base identifier."""
        return self.base.tracks_separable

    def estimate(self, m: Measurements, dx_m: float = DEFAULT_OUTPUT_DX_M) -> ProfileEstimate:
        """Offline: calibrate on the whole record and identify on the fitted car.

        The book car when the record cannot be calibrated on (as ``road-id identify --calibrate``).
        """
        try:
            car = calibrate(self.book, m).fitted
        except (CalibrationError, NotConverged):
            car = self.book
        return identifier_on_car(self.base, car).estimate(m, dx_m)

    def stream(self, input_rate_hz: float, dx_m: float, update_s: float) -> CalibratingStream:
        """Return a :class:`CalibratingStream` emitting on a ``dx_m`` (m) grid."""
        return CalibratingStream(self, input_rate_hz, dx_m, update_s)

    def arrays(self) -> dict[str, np.ndarray]:
        """Return the base identifier's arrays."""
        return self.base.arrays()
