"""Online identification: samples in, newly identified stretches of road out (no ROS here).

:class:`OnlineIdentifier` is what the node drives. It checks and counts the samples, places them
on the road (distance from odometry after a reset, then the integral of speed) and hands them to
the identifier's :class:`~road_id.identification.protocol.ProfileStream`, whatever the method.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from road_id.identification.profile import DEFAULT_OUTPUT_DX_M, ProfileEstimate
from road_id.identification.protocol import Identifier
from road_id.series import body_channels, trapezoid_distance
from road_id.signals import ImuChannels


@dataclass
class OnlineStats:
    """Counters for diagnostics."""

    samples: int = 0
    invalid: int = 0
    emitted_points: int = 0
    resets: int = 0
    out_of_distribution: float = 0.0
    lift_off: float = 0.0  # share of the latest stretch with a tyre probably in the air
    gaps: list[tuple[float, float]] = field(default_factory=list)


class OnlineIdentifier:
    """Streaming wrapper over any :class:`~road_id.identification.protocol.Identifier`."""

    def __init__(
        self,
        identifier: Identifier,
        input_rate_hz: float,
        *,
        dx_m: float = DEFAULT_OUTPUT_DX_M,
        update_s: float = 0.25,
    ) -> None:
        self.identifier = identifier
        self.method = identifier.name
        self.use_roll = identifier.use_roll
        self.band_m = identifier.band_m
        self.input_rate_hz = float(input_rate_hz)
        self.dx_m = dx_m
        self._stream = identifier.stream(self.input_rate_hz, dx_m, update_s)
        self._update_s = float(update_s)
        self.stats = OnlineStats()
        self.reset()

    @property
    def stream(self):
        """The identifier's :class:`~road_id.identification.protocol.ProfileStream`."""
        return self._stream

    @property
    def update_s(self) -> float:
        """Return the update period (s); a stream that emits once final does not use it."""
        return self._update_s

    @update_s.setter
    def update_s(self, value: float) -> None:
        self._update_s = float(value)
        if hasattr(self._stream, "update_s"):
            self._stream.update_s = self._update_s

    def reset(self) -> None:
        """Forget the buffer (after a backward time jump or a long gap); distance restarts."""
        self._last: tuple[float, float, float] | None = (
            None  # time, speed, distance of the last sample
        )
        self._distance0 = 0.0
        self._stream.reset()

    @property
    def last_time_s(self) -> float | None:
        """Time (s) of the newest sample pushed since the last reset; None before any."""
        return None if self._last is None else self._last[0]

    @property
    def latency_s(self) -> float:
        """Time from the front axle passing a point to its estimate being emitted (s)."""
        u = self._last[1] if self._last is not None and self._last[1] > 0 else 80 / 3.6
        return self._stream.latency_s(u)

    def push(
        self,
        time_s: np.ndarray,
        speed_mps: np.ndarray,
        body_acc: np.ndarray,
        distance_start_m: float | None = None,
        valid: np.ndarray | None = None,
        imu: ImuChannels | None = None,
    ) -> list[ProfileEstimate]:
        """Append samples (time s, speed m/s, [z5'', z6'', z7'']); returns new final stretches.

        ``distance_start_m`` places the first sample after a reset on the road (e.g. odometry's
        distance, so published profiles share the odom frame); later distances integrate speed.
        ``valid`` marks samples the source already distrusts (e.g. a resampler's masked gaps);
        non-finite values are invalid in any case. ``imu``: the IMU's own channels on the same
        samples (a converter's :attr:`~road_id.streaming.MeasurementChunk.imu`), for the
        identifiers that measure them directly (``kalman``), as offline.
        """
        t = np.asarray(time_s, dtype=float).ravel()
        if t.size == 0:
            return []
        u = np.broadcast_to(np.asarray(speed_mps, dtype=float), t.shape).copy()
        a = np.asarray(body_acc, dtype=float).reshape(t.size, 3).copy()
        ok = (
            np.isfinite(t)
            & np.isfinite(u)
            & np.all(np.isfinite(a[:, body_channels(self.use_roll)]), axis=1)
        )
        if valid is not None:
            ok &= np.asarray(valid, dtype=bool).ravel()
        self.stats.samples += t.size
        self.stats.invalid += int((~ok).sum())
        if not self.use_roll:
            a[:, 1] = np.nan
        if self._last is None:
            if distance_start_m is not None and np.isfinite(distance_start_m):
                self._distance0 = float(distance_start_m)
            self._last = (float(t[0]), float(u[0]), self._distance0)
        prev_t, prev_u, prev_d = self._last
        d = trapezoid_distance(
            np.concatenate([[prev_t], t]), np.concatenate([[prev_u], u]), prev_d
        )[1:]
        finite = u[np.isfinite(u)]
        # The speed held over a non-finite stretch is the last finite one (trapezoid_distance).
        self._last = (float(t[-1]), float(finite[-1]) if finite.size else prev_u, float(d[-1]))
        if imu is not None and imu.specific_force_mps2.shape != (t.size, 3):
            raise ValueError("imu channels must be (n, 3) on the pushed samples")
        return self._count(self._stream.push(t, u, a, ok, d, imu))

    def flush(self) -> list[ProfileEstimate]:
        """Emit what the buffer still holds at the end of a drive."""
        return self._count(self._stream.flush())

    def _count(self, out: list[ProfileEstimate]) -> list[ProfileEstimate]:
        self.stats.emitted_points += sum(len(e) for e in out)
        self.stats.out_of_distribution = self._stream.out_of_distribution
        self.stats.lift_off = float(getattr(self._stream, "lift_off", 0.0))
        return out
