"""The model-based identifier: the Kalman filter and fixed-lag smoother on the 7-DOF car.

It needs no training: it knows the car (its YAML) and the speed, estimates the raw elevation
under each tyre and band-limits it on the same distance grid as the learned identifiers. See
docs/identifiers/kalman.md.
"""

from __future__ import annotations

from dataclasses import fields, replace

import numpy as np

from road_id.errors import UserError
from road_id.identification.kalman import (
    KalmanConfig,
    KalmanRoadEstimator,
    RoadEstimate,
    estimate_road,
    estimator_input,
)
from road_id.identification.profile import DEFAULT_OUTPUT_DX_M, ProfileEstimate, band_limit_raw
from road_id.identification.targets import DEFAULT_BAND_M
from road_id.model.vehicle import Vehicle
from road_id.resampling import grid_rate_hz
from road_id.signals import ImuChannels, Measurements

# online: a point is final once this much road lies beyond it (band-pass edge)
BAND_MARGIN_M = 90.0
BUFFER_M = 400.0  # online: raw estimate kept for the zero-phase band-pass


def native_step(grid_rate_hz: float, input_rate_hz: float | None) -> int:
    """Every how many grid samples the stream's own rate takes one (1: the grid is its rate)."""
    if not input_rate_hz:
        return 1
    return max(1, int(round(grid_rate_hz / input_rate_hz)))


def native_rate(m: Measurements) -> Measurements:
    """Return the measurements at the stream's own rate when the grid upsampled them.

    A 100 Hz IMU arrives on a 200 Hz grid (the learned identifiers' base rate); the smoother
    models its anti-alias filter at its own rate, so it takes every k-th grid sample instead.
    """
    if m.input_rate_hz is None or len(m) < 2:
        return m
    k = native_step(m.rate_hz, m.input_rate_hz)
    if k < 2:
        return m
    every = slice(None, None, k)
    imu = (
        None
        if m.imu is None
        else ImuChannels(
            m.imu.specific_force_mps2[every], m.imu.gyro_radps[every], m.imu.position_m
        )
    )
    return replace(
        m,
        time_s=m.time_s[every],
        speed_mps=m.speed_mps[every],
        body_acc=m.body_acc[every],
        valid=m.valid[every],
        imu=imu,
    )


class KalmanIdentifier:
    """Offline and streaming model-based identification of one car (an :class:`Identifier`)."""

    name = "kalman"

    def __init__(
        self,
        vehicle: Vehicle,
        use_roll: bool = False,
        band_m: tuple[float, float] = DEFAULT_BAND_M,
    ) -> None:
        self.vehicle = vehicle
        self.use_roll = bool(use_roll)
        self.band_m = band_m
        # The IMU's own low-pass (vehicle YAML imu.lowpass_hz) is modelled on its channels.
        self.config = KalmanConfig(
            use_roll=self.use_roll, sensor_lowpass_hz=vehicle.imu_lowpass_hz
        )

    @property
    def tracks_separable(self) -> bool:
        """True with roll: the smoother then estimates each track."""
        return self.use_roll

    def estimate(self, m: Measurements, dx_m: float = DEFAULT_OUTPUT_DX_M) -> ProfileEstimate:
        """Smooth the whole record; points the smoother flags ``missing`` are left out.

        With the IMU's own channels (``m.imu``) the smoother measures them at the IMU's lever
        arm (gyro rates as measured); otherwise the body-centroid accelerations. Without
        ``use_roll`` only the axle average is published.
        """
        raw = estimate_road(self.vehicle, native_rate(m), self.use_roll, self.config)
        return band_limit_raw(raw, self.band_m, dx_m, self.use_roll, self.name)

    def stream(self, input_rate_hz: float, dx_m: float, update_s: float) -> "KalmanStream":
        """Return a :class:`KalmanStream` emitting on a ``dx_m`` (m) grid.

        The samples arrive on the resampler's grid for a stream at ``input_rate_hz`` (the nominal
        rate of the raw stream); the smoother takes them at the stream's own rate, as offline
        (:func:`native_rate`). ``update_s`` is not needed: it emits once a stretch is final.
        """
        return KalmanStream(self, dx_m, input_rate_hz)

    def arrays(self) -> dict[str, np.ndarray]:
        """Return no arrays: the model is the vehicle file."""
        return {}


class KalmanStream:
    """The smoother's fixed-lag output band-limited on a sliding distance buffer, as offline.

    It is given what the offline identifier is given (:func:`.kalman.estimator_input`): the
    IMU's own channels at its lever arm when they come with the samples, else the centroid
    accelerations; the layout is fixed by the first chunk after a reset.
    """

    def __init__(
        self, identifier: KalmanIdentifier, dx_m: float, input_rate_hz: float | None = None
    ) -> None:
        self.identifier = identifier
        self.dx_m = dx_m
        self._every = (
            1 if input_rate_hz is None else native_step(grid_rate_hz(input_rate_hz), input_rate_hz)
        )
        # the latency depends on the lag and block settings only, not on the input layout
        self._timing = KalmanRoadEstimator(identifier.vehicle, identifier.config)
        self.reset()

    @property
    def out_of_distribution(self) -> float:
        """Always 0: a model-based identifier has no training data."""
        return 0.0

    def reset(self) -> None:
        """Forget the smoother's state and the buffered estimate."""
        self._kalman: KalmanRoadEstimator | None = None  # made at the first push
        self._average_only = False
        self._distance0 = 0.0
        self._seen = 0  # grid samples pushed since the reset (for the native-rate pick)
        self._raw: RoadEstimate | None = None
        self._emitted_to_m = -np.inf

    def latency_s(self, speed_mps: float) -> float:
        """Return the smoother's lag plus the band-pass margin at ``speed_mps`` (s).

        A non-positive speed is taken as 80 km/h.
        """
        u = speed_mps if speed_mps > 0 else 80 / 3.6
        return self._timing.latency_s(u) + BAND_MARGIN_M / u

    def push(
        self,
        time_s: np.ndarray,
        speed_mps: np.ndarray,
        body_acc: np.ndarray,
        valid: np.ndarray,
        distance_m: np.ndarray,
        imu: ImuChannels | None = None,
    ) -> list[ProfileEstimate]:
        """Smooth the samples (invalid ones as gaps); return the newly final stretch, if any.

        ``imu``: the IMU's own channels on the same samples (then measured at the lever arm).
        """
        n = np.asarray(time_s).size
        pick = np.flatnonzero((self._seen + np.arange(n)) % self._every == 0)
        self._seen += n
        if not pick.size:
            return []
        if imu is not None:
            imu = ImuChannels(imu.specific_force_mps2[pick], imu.gyro_radps[pick], imu.position_m)
        ident = self.identifier
        m = Measurements(
            np.asarray(time_s, dtype=float)[pick],
            np.asarray(speed_mps, dtype=float)[pick],
            np.asarray(body_acc, dtype=float)[pick],
            ident.use_roll,
            np.asarray(valid, dtype=bool)[pick],
            imu=imu,
        )
        channels, config, average_only = estimator_input(m, ident.use_roll, ident.config)
        if self._kalman is None:
            self._kalman = KalmanRoadEstimator(ident.vehicle, config)
            self._average_only = average_only
            # the smoother counts distance from its first sample; the caller's frame (odom)
            self._distance0 = float(np.asarray(distance_m, dtype=float)[pick[0]])
        elif (config.imu_position_m is None) != (self._kalman.config.imu_position_m is None):
            raise ValueError("the input layout (IMU channels or not) changed without a reset")
        buf = self._raw = self._buffered(self._kalman.push(m.time_s, m.speed_mps, channels))
        if buf is None or buf.distance_m[-1] - buf.distance_m[0] < 2 * BAND_MARGIN_M:
            return []
        cut = int(np.searchsorted(buf.distance_m, buf.distance_m[-1] - BUFFER_M))
        self._raw = RoadEstimate(
            **{f.name: getattr(buf, f.name)[cut:] for f in fields(RoadEstimate)}
        )
        return self._final(buf)

    def _buffered(self, new: RoadEstimate | None) -> RoadEstimate | None:
        """Return the raw buffer with the smoother's new stretch (in the caller's frame)."""
        if new is not None:
            new = replace(new, distance_m=new.distance_m + self._distance0)
            if self._average_only:
                new = new.average_only()
        return RoadEstimate.concatenate([self._raw, new])

    def _final(self, buf: RoadEstimate) -> list[ProfileEstimate]:
        """Band-limit ``buf``; emit its points not yet emitted and BAND_MARGIN_M from its end."""
        ident = self.identifier
        est = band_limit_raw(buf, ident.band_m, self.dx_m, ident.use_roll, ident.name)
        final = (est.distance_m > self._emitted_to_m + 1e-9) & (
            est.distance_m <= buf.distance_m[-1] - BAND_MARGIN_M
        )
        if not final.any():
            return []
        out = est.subset(final)
        self._emitted_to_m = float(out.distance_m[-1])
        return [out]

    def flush(self) -> list[ProfileEstimate]:
        """End of the record (a gap that resets the stream, or the end of a drive): emit the rest.

        The smoother's last stretch (its lag, some 150 m at 80 km/h) is smoothed with the data
        there is, as the offline estimate does at the end of a record, and band-limited over the
        buffer. The last :data:`BAND_MARGIN_M` stay unpublished: there the band-pass edge sees
        the buffer, not the record, and live would differ from offline (by 17 % RMS over the
        last 50 m on a 600 m drive). The stream is spent afterwards (reset() comes next).
        """
        if self._kalman is None:
            return []
        try:
            new = self._kalman.finish()
        except UserError:  # too few samples since the reset: nothing to estimate
            new = None
        buf = self._buffered(new)
        self._kalman, self._raw = None, None
        if buf is None or buf.distance_m.size < 2:
            return []
        return self._final(buf)
