"""Physical plausibility of vibration samples: values no sensor can report are faults, not data.

A MEMS accelerometer or gyro saturates at its full-scale range, so a finite reading beyond that
range (a bit flip, a driver fault, 1e30 from a bad cast) cannot be a measurement. Such samples
are to be masked like NaN (never integrated into a road estimate), counted and reported.

Both the offline signal path and the ``road_identifier`` node use :func:`beyond_range`; the
limits are the sensor's, not tuned to any drive. Units SI: m/s^2, rad/s, rad/s^2.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

STANDARD_GRAVITY_MPS2 = 9.80665

__all__ = ["SensorRange", "DEFAULT_RANGE", "beyond_range", "imu_beyond_range", "body_beyond_range"]


@dataclass(frozen=True)
class SensorRange:
    """Full-scale ranges of the vibration sensors (absolute values, SI).

    Attributes:
        accel_mps2: accelerometer full scale (specific force, gravity included), m/s^2.
            Default 40 g, a high-range automotive IMU: the paper car on an ISO 8608 class H
            road at 120 km/h peaks near 18 g, so real roads stay well inside it.
        gyro_radps: gyro full scale, rad/s (default 2000 deg/s, the common MEMS maximum).
        angular_accel_radps2: bound on body angular acceleration, rad/s^2 (for inputs that carry
            angular acceleration instead of rate; class H at 120 km/h peaks near 210 rad/s^2).
    """

    accel_mps2: float = 40.0 * STANDARD_GRAVITY_MPS2
    gyro_radps: float = float(np.deg2rad(2000.0))
    angular_accel_radps2: float = 2000.0

    def __post_init__(self) -> None:
        for name in ("accel_mps2", "gyro_radps", "angular_accel_radps2"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a finite value > 0, got {value}")


DEFAULT_RANGE = SensorRange()


def beyond_range(values: np.ndarray, limits: np.ndarray | float) -> np.ndarray:
    """Rows holding a finite value whose magnitude exceeds its column's limit.

    Args:
        values: (n, k) or (n,) samples.
        limits: (k,) per-column full scale, or one scalar for all columns (same units as values).

    Returns:
        (n,) bool. NaN/Inf entries are *not* flagged here: they are invalid, a separate count.
    """
    v = np.asarray(values, dtype=float)
    if v.ndim == 1:
        v = v[:, None]
    lim = np.broadcast_to(np.asarray(limits, dtype=float), (v.shape[1],))
    with np.errstate(invalid="ignore"):
        return np.any(np.isfinite(v) & (np.abs(v) > lim), axis=1)


def imu_beyond_range(
    specific_force_mps2: np.ndarray, gyro_radps: np.ndarray, sensor: SensorRange = DEFAULT_RANGE
) -> np.ndarray:
    """(n,) rows where an IMU channel (specific force (n, ka), gyro (n, kg)) is beyond range."""
    return beyond_range(specific_force_mps2, sensor.accel_mps2) | beyond_range(
        gyro_radps, sensor.gyro_radps
    )


def body_beyond_range(body_acc: np.ndarray, sensor: SensorRange = DEFAULT_RANGE) -> np.ndarray:
    """(n,) rows of body accelerations ``[z'' (m/s^2), phi'', theta'' (rad/s^2)]`` beyond range."""
    acc = np.asarray(body_acc, dtype=float)
    if acc.ndim != 2 or acc.shape[1] != 3:
        raise ValueError(f"body_acc must be (n, 3) [z'', phi'', theta''], got shape {acc.shape}")
    limits = np.array(
        [sensor.accel_mps2, sensor.angular_accel_radps2, sensor.angular_accel_radps2]
    )
    return beyond_range(acc, limits)
