"""What every road identifier provides, offline and online (see docs/identifiers/README.md).

An identifier turns :class:`~road_id.signals.Measurements` (time, speed, body accelerations, and
the IMU's own channels when the source was an IMU) into a band-limited
:class:`~road_id.identification.profile.ProfileEstimate` of the road under the front tyres.
Online, a :class:`ProfileStream` takes the same samples in chunks and returns the stretches of
road that became final; what it emits equals the offline estimate of the whole record.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from road_id.identification.profile import DEFAULT_OUTPUT_DX_M, ProfileEstimate
from road_id.signals import ImuChannels, Measurements


class ProfileStream(Protocol):
    """Streaming side of an identifier: chunks of valid-marked samples in, final stretches out."""

    def push(
        self,
        time_s: np.ndarray,
        speed_mps: np.ndarray,
        body_acc: np.ndarray,
        valid: np.ndarray,
        distance_m: np.ndarray,
        imu: ImuChannels | None = None,
    ) -> list[ProfileEstimate]:
        """Append samples (s, m/s, [z5'', z6'', z7''], validity, front-axle distance in m).

        ``imu``: the IMU's own channels on the same samples when the source is an IMU (as
        :attr:`Measurements.imu` offline); an identifier that does not use them ignores them.
        """
        ...

    def flush(self) -> list[ProfileEstimate]:
        """Emit what can still be resolved at the end of a drive."""
        ...

    def reset(self) -> None:
        """Forget all buffered samples (after a reset of the input)."""
        ...

    def latency_s(self, speed_mps: float) -> float:
        """Time (s) from the front axle passing a point to its estimate being emitted."""
        ...

    @property
    def out_of_distribution(self) -> float:
        """Share of the latest estimate outside the identifier's training data (0 if n/a)."""
        ...


class Identifier(Protocol):
    """A road identifier; each entry of :mod:`road_id.identification.registry` builds one."""

    name: str  # the registry name, e.g. "grnn" or "kalman"
    band_m: tuple[float, float]  # wavelength band (m) of the published profile
    use_roll: bool  # uses roll (and then separates the left and right tracks)

    @property
    def tracks_separable(self) -> bool:
        """True when left and right estimates are separate tracks, not both the axle average."""
        ...

    def estimate(self, m: Measurements, dx_m: float = DEFAULT_OUTPUT_DX_M) -> ProfileEstimate:
        """Return the band-limited profile of a whole record on a ``dx_m`` (m) distance grid."""
        ...

    def stream(self, input_rate_hz: float, dx_m: float, update_s: float) -> ProfileStream:
        """Return a streaming identifier for samples arriving at ``input_rate_hz`` (Hz).

        It emits on a ``dx_m`` (m) grid, identifying every ``update_s`` (s) of new data.
        """
        ...

    def arrays(self) -> dict[str, np.ndarray]:
        """Return the fitted model's arrays (empty for a model-based identifier)."""
        ...
