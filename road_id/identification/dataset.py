"""Drives prepared for identification: decimated inputs, front-axle distance, band-limited truth.

Ground truth, when known, is the road under the front tyres. The fair target is band-limited
(0.5-30 m wavelength by default, docs/identifiability.md section 1): truth is resampled onto a
uniform distance grid, band-passed there (zero phase) and read back at each identifier sample's
front-axle position.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from road_id.identification.features import Decimated, FeatureConfig, decimate
from road_id.identification.targets import DEFAULT_BAND_M, bandpass_distance, to_distance_grid
from road_id.model.vehicle import Vehicle
from road_id.series import trapezoid_distance
from road_id.signals import Measurements

TRUTH_GRID_DX_M = 0.05


def front_axle_distance(time_s: np.ndarray, speed_mps: np.ndarray) -> np.ndarray:
    """Front-axle distance (m) from the first sample: the trapezoidal integral of speed."""
    return trapezoid_distance(time_s, speed_mps)


@dataclass
class PreparedDrive:
    """One drive at the identifier rate.

    Targets are (n, 3): [left, right, average] front tracks (m).
    """

    dec: Decimated
    distance_m: np.ndarray
    band_m: tuple[float, float]
    target_band: np.ndarray | None = None
    target_raw: np.ndarray | None = None
    meta: dict = field(default_factory=dict)
    # Kept only for identifiers that run their own first stage on the measurements: the
    # measurements, the front-axle distance (m) of each of their samples and the front-track
    # truth (n, 2) (m) there.
    source: Measurements | None = None
    truth_distance_m: np.ndarray | None = None
    truth_front_m: np.ndarray | None = None

    def __len__(self) -> int:
        return self.distance_m.size


@dataclass
class TrainingDrives:
    """Simulated drives a learned identifier is fitted on, by training speed (m/s).

    ``first`` holds one drive per speed and class, ``validation`` one class-C drive per speed (for
    penalty and spread selection); ``more()`` simulates a second, independent set on demand (for a
    stage fitted on the residuals of the first).
    """

    config: FeatureConfig
    first: dict[float, list[PreparedDrive]]
    validation: dict[float, list[PreparedDrive]]
    more: Callable[[], list[PreparedDrive]]
    n_centres: int | None
    progress: Callable[[str], None]
    vehicle: Vehicle | None = None  # the car the drives were simulated with

    @property
    def all_first(self) -> list[PreparedDrive]:
        """Every drive of ``first``, all speeds together."""
        return [d for ds in self.first.values() for d in ds]

    @property
    def all_validation(self) -> list[PreparedDrive]:
        """Every drive of ``validation``, all speeds together."""
        return [d for ds in self.validation.values() for d in ds]


def band_truth(
    distance_m: np.ndarray,
    q_front: np.ndarray,
    at_m: np.ndarray,
    band_m: tuple[float, float] = DEFAULT_BAND_M,
) -> np.ndarray:
    """Return band-limited [left, right, avg] truth (len(at_m), 3) at ``at_m`` (m).

    ``q_front`` (n, 2) are the front-track heights (m) at ``distance_m``.
    """
    grid, tracks = to_distance_grid(distance_m, q_front, TRUTH_GRID_DX_M)
    filtered = bandpass_distance(tracks, TRUTH_GRID_DX_M, band_m)
    left = np.interp(at_m, grid, filtered[:, 0])
    right = np.interp(at_m, grid, filtered[:, 1])
    return np.column_stack([left, right, 0.5 * (left + right)])


def prepare(
    m: Measurements,
    rate_hz: float,
    q_front: np.ndarray | None = None,
    band_m: tuple[float, float] = DEFAULT_BAND_M,
    meta: dict | None = None,
    distance_m: np.ndarray | None = None,
    keep_source: bool = False,
    truth_distance_m: np.ndarray | None = None,
) -> PreparedDrive:
    """Decimate measurements to ``rate_hz``; add targets when ``q_front`` is given.

    ``q_front`` (n, 2) is the front-track truth (m) at the input samples.

    ``distance_m`` (front-axle distance per input sample) defaults to the integral of speed from 0.
    ``keep_source`` keeps the measurements and the truth in the result. ``truth_distance_m``:
    ``q_front`` is given at these front-axle distances (m, the frame of ``distance_m``) instead
    of at the input samples (the road itself on a fine grid).
    """
    dist_full = (
        front_axle_distance(m.time_s, m.speed_mps)
        if distance_m is None
        else np.asarray(distance_m)
    )
    dec = decimate(m, rate_hz)
    r = max(1, int(round(m.rate_hz / rate_hz)))
    dist = dist_full[::r]
    target_band = target_raw = None
    truth_at = dist_full if truth_distance_m is None else np.asarray(truth_distance_m, dtype=float)
    if q_front is not None:
        q_front = np.asarray(q_front, dtype=float)
        target_band = band_truth(truth_at, q_front, dist, band_m)
        raw = (
            q_front[::r]
            if truth_distance_m is None
            else np.column_stack([np.interp(dist, truth_at, q_front[:, j]) for j in range(2)])
        )
        target_raw = np.column_stack([raw, raw.mean(axis=1)])
    return PreparedDrive(
        dec=dec,
        distance_m=dist,
        band_m=band_m,
        target_band=target_band,
        target_raw=target_raw,
        meta=dict(meta or {}),
        source=m if keep_source else None,
        truth_distance_m=truth_at if keep_source else None,
        truth_front_m=q_front if keep_source else None,
    )
