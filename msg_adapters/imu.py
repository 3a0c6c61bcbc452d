"""IMU samples: ``sensor_msgs/Imu`` <-> numpy, following REP 145 and the message definition.

Conventions (REP 103 axes of the IMU frame, default ``imu_link``: x forward, y left, z up):

* ``linear_acceleration`` is the **specific force** in m/s^2, the quantity an
  accelerometer measures: a level IMU at rest reads ``(0, 0, +9.80665)``. The caller
  supplies it; this module never adds or removes gravity.
* ``angular_velocity`` is in rad/s about the IMU axes.
* No orientation estimate: ``orientation`` is the identity quaternion and
  ``orientation_covariance[0] = -1`` (the Imu.msg marker for "no estimate, disregard").
* Covariances are row-major 3x3 (9 values). Known noise variances go on the diagonal
  (:func:`diagonal_covariance`); an **unknown** covariance is all zeros, as Imu.msg
  defines. ``-1`` in element 0 would tell every consumer to disregard that
  measurement, so it is used only for the absent orientation.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from sensor_msgs.msg import Imu

from msg_adapters._checks import integer, text, vector
from msg_adapters.time import make_header, to_ns

DEFAULT_IMU_FRAME = "imu_link"
STANDARD_GRAVITY_MPS2 = 9.80665
NO_ESTIMATE = -1.0  # element 0 of a covariance: the measurement is absent (Imu.msg)

__all__ = [
    "DEFAULT_IMU_FRAME",
    "STANDARD_GRAVITY_MPS2",
    "NO_ESTIMATE",
    "ImuSample",
    "diagonal_covariance",
    "make_imu_msg",
    "imu_to_msg",
    "imu_from_msg",
    "imu_batch_from_msgs",
]

_UNKNOWN_COVARIANCE = np.zeros(9)
_UNKNOWN_COVARIANCE.setflags(write=False)
_NO_ORIENTATION_COVARIANCE = np.array([NO_ESTIMATE, 0, 0, 0, 0, 0, 0, 0, 0], dtype=np.float64)


def diagonal_covariance(variances: Any) -> np.ndarray:
    """Row-major 3x3 covariance (9,) with ``variances`` (3,) on the diagonal.

    Units: (m/s^2)^2 for the accelerometer, (rad/s)^2 for the gyro. A scalar is used
    for all three axes. Raises ValueError for negative or non-finite variances.
    """
    var = np.broadcast_to(np.asarray(variances, dtype=np.float64), (3,))
    var = vector(var, 3, "variances")
    if np.any(var < 0):
        raise ValueError(f"variances: must be >= 0, got {var.tolist()}")
    return np.diag(var).reshape(9)


def _covariance(value: Any, name: str) -> np.ndarray:
    if value is None:
        return _UNKNOWN_COVARIANCE
    return vector(value, 9, name, finite=False)


@dataclass(frozen=True, eq=False)  # eq=False: numpy fields make == ambiguous
class ImuSample:
    """One IMU reading.

    Attributes:
        stamp_ns: acquisition time, int nanoseconds.
        frame_id: the IMU's TF frame (REP 103 axes), default ``imu_link``.
        specific_force_mps2: (3,) specific force in m/s^2, gravity included (+9.80665 on z
            when level at rest).
        angular_velocity_radps: (3,) angular rate in rad/s.
        linear_acceleration_covariance: (9,) row-major, (m/s^2)^2; zeros = unknown.
        angular_velocity_covariance: (9,) row-major, (rad/s)^2; zeros = unknown.

    Arrays are stored as read-only float64 copies. Values are not checked for
    finiteness here (a decoded message may hold NaN); :func:`imu_to_msg` checks.
    """

    stamp_ns: int
    frame_id: str
    specific_force_mps2: np.ndarray
    angular_velocity_radps: np.ndarray
    linear_acceleration_covariance: np.ndarray = None  # type: ignore[assignment]  # None -> zeros (unknown)
    angular_velocity_covariance: np.ndarray = None  # type: ignore[assignment]

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "stamp_ns", integer(self.stamp_ns, "stamp_ns"))
        set_(self, "frame_id", text(self.frame_id, "frame_id"))
        set_(
            self,
            "specific_force_mps2",
            vector(self.specific_force_mps2, 3, "specific_force_mps2", finite=False),
        )
        set_(
            self,
            "angular_velocity_radps",
            vector(self.angular_velocity_radps, 3, "angular_velocity_radps", finite=False),
        )
        set_(
            self,
            "linear_acceleration_covariance",
            _covariance(self.linear_acceleration_covariance, "linear_acceleration_covariance"),
        )
        set_(
            self,
            "angular_velocity_covariance",
            _covariance(self.angular_velocity_covariance, "angular_velocity_covariance"),
        )

    @property
    def has_valid_data(self) -> bool:
        """True when both vectors are finite and no covariance has the -1 "no estimate" marker."""
        return bool(
            np.all(np.isfinite(self.specific_force_mps2))
            and np.all(np.isfinite(self.angular_velocity_radps))
            and self.linear_acceleration_covariance[0] != NO_ESTIMATE
            and self.angular_velocity_covariance[0] != NO_ESTIMATE
        )


def make_imu_msg(
    stamp_ns: int,
    specific_force_mps2: Any,
    angular_velocity_radps: Any,
    frame_id: str = DEFAULT_IMU_FRAME,
    linear_acceleration_covariance: Any = None,
    angular_velocity_covariance: Any = None,
    *,
    check_finite: bool = True,
) -> Imu:
    """``sensor_msgs/Imu`` from plain values (the fast path for a publisher at 1 kHz).

    Args:
        stamp_ns: int nanoseconds.
        specific_force_mps2: (3,) m/s^2 in ``frame_id``, gravity included.
        angular_velocity_radps: (3,) rad/s.
        frame_id: TF frame of the IMU.
        linear_acceleration_covariance, angular_velocity_covariance: (9,) row-major or None
            (= unknown, zeros).
        check_finite: refuse NaN/Inf vectors (ValueError). Only fault-injection tests turn it off.
    """
    force = vector(specific_force_mps2, 3, "specific_force_mps2", finite=check_finite)
    rate = vector(angular_velocity_radps, 3, "angular_velocity_radps", finite=check_finite)
    msg = Imu(header=make_header(stamp_ns, frame_id))
    msg.orientation_covariance = _NO_ORIENTATION_COVARIANCE.copy()
    msg.linear_acceleration.x, msg.linear_acceleration.y, msg.linear_acceleration.z = (
        float(v) for v in force
    )
    msg.angular_velocity.x, msg.angular_velocity.y, msg.angular_velocity.z = (
        float(v) for v in rate
    )
    msg.linear_acceleration_covariance = np.array(
        _covariance(linear_acceleration_covariance, "linear_acceleration_covariance")
    )
    msg.angular_velocity_covariance = np.array(
        _covariance(angular_velocity_covariance, "angular_velocity_covariance")
    )
    return msg


def imu_to_msg(sample: ImuSample, *, check_finite: bool = True) -> Imu:
    """Build the ``sensor_msgs/Imu`` for ``sample`` (REP 145, no orientation).

    ValueError on NaN/Inf unless ``check_finite=False``.
    """
    return make_imu_msg(
        sample.stamp_ns,
        sample.specific_force_mps2,
        sample.angular_velocity_radps,
        sample.frame_id,
        sample.linear_acceleration_covariance,
        sample.angular_velocity_covariance,
        check_finite=check_finite,
    )


def imu_from_msg(msg: Imu) -> ImuSample:
    """Return an :class:`ImuSample` holding the message's values verbatim.

    The orientation is ignored; NaN is passed through.
    """
    la, av = msg.linear_acceleration, msg.angular_velocity
    return ImuSample(
        stamp_ns=to_ns(msg.header.stamp),
        frame_id=msg.header.frame_id,
        specific_force_mps2=(la.x, la.y, la.z),
        angular_velocity_radps=(av.x, av.y, av.z),
        linear_acceleration_covariance=msg.linear_acceleration_covariance,
        angular_velocity_covariance=msg.angular_velocity_covariance,
    )


def imu_batch_from_msgs(msgs: Iterable[Imu]) -> dict[str, np.ndarray]:
    """Stack Imu messages into arrays, in the given order (no sorting, nothing dropped).

    Returns a dict:
        ``stamp_ns`` (N,) int64 ns; ``specific_force`` (N, 3) m/s^2 (gravity included);
        ``gyro`` (N, 3) rad/s; ``valid`` (N,) bool: both vectors finite and neither
        covariance marked -1 ("no estimate").
    """
    items: Sequence[Imu] = msgs if isinstance(msgs, Sequence) else list(msgs)
    n = len(items)
    stamp = np.empty(n, dtype=np.int64)
    values = np.empty((n, 6), dtype=np.float64)
    marked = np.zeros(n, dtype=bool)
    for i, msg in enumerate(items):
        stamp[i] = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        la, av = msg.linear_acceleration, msg.angular_velocity
        values[i] = (la.x, la.y, la.z, av.x, av.y, av.z)
        marked[i] = (
            msg.linear_acceleration_covariance[0] == NO_ESTIMATE
            or msg.angular_velocity_covariance[0] == NO_ESTIMATE
        )
    valid = np.all(np.isfinite(values), axis=1) & ~marked
    return {
        "stamp_ns": stamp,
        "specific_force": values[:, :3].copy(),
        "gyro": values[:, 3:].copy(),
        "valid": valid,
    }
