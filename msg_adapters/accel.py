"""Body accelerations: ``geometry_msgs/AccelStamped`` <-> numpy.

Convention used by road_id on ``body/accel`` (frame ``base_link``, REP 103 axes:
x forward, y left, z up, origin at the sprung-mass centroid):

* ``accel.linear.z``  = z5'': vertical acceleration of the body centroid, m/s^2,
  **gravity removed** (0 at rest), positive up;
* ``accel.angular.x`` = z6'': roll angular acceleration, rad/s^2, positive right-hand about x;
* ``accel.angular.y`` = z7'': pitch angular acceleration, rad/s^2, positive right-hand about y;
* the other three components are 0 when the model does not produce them.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
from geometry_msgs.msg import AccelStamped

from msg_adapters._checks import integer, scalar, text, vector
from msg_adapters.time import make_header, to_ns

DEFAULT_BODY_FRAME = "base_link"

__all__ = [
    "DEFAULT_BODY_FRAME",
    "AccelSample",
    "accel_to_msg",
    "accel_from_msg",
    "body_accel_msg",
    "body_accel_from_msg",
    "accel_batch_from_msgs",
]


@dataclass(frozen=True, eq=False)  # eq=False: numpy fields make == ambiguous
class AccelSample:
    """One ``AccelStamped`` reading.

    Attributes:
        stamp_ns: int nanoseconds.
        frame_id: TF frame of the vectors (``base_link`` for road_id).
        linear_mps2: (3,) linear acceleration, m/s^2 (road_id: gravity removed).
        angular_radps2: (3,) angular acceleration, rad/s^2.
    """

    stamp_ns: int
    frame_id: str
    linear_mps2: np.ndarray
    angular_radps2: np.ndarray

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "stamp_ns", integer(self.stamp_ns, "stamp_ns"))
        set_(self, "frame_id", text(self.frame_id, "frame_id"))
        set_(self, "linear_mps2", vector(self.linear_mps2, 3, "linear_mps2", finite=False))
        set_(
            self, "angular_radps2", vector(self.angular_radps2, 3, "angular_radps2", finite=False)
        )


def accel_to_msg(sample: AccelSample, *, check_finite: bool = True) -> AccelStamped:
    """Build the ``geometry_msgs/AccelStamped`` for ``sample``.

    ValueError on NaN/Inf unless ``check_finite=False``.
    """
    linear = vector(sample.linear_mps2, 3, "linear_mps2", finite=check_finite)
    angular = vector(sample.angular_radps2, 3, "angular_radps2", finite=check_finite)
    msg = AccelStamped(header=make_header(sample.stamp_ns, sample.frame_id))
    msg.accel.linear.x, msg.accel.linear.y, msg.accel.linear.z = (float(v) for v in linear)
    msg.accel.angular.x, msg.accel.angular.y, msg.accel.angular.z = (float(v) for v in angular)
    return msg


def accel_from_msg(msg: AccelStamped) -> AccelSample:
    """:class:`AccelSample` with the message's values verbatim (NaN passed through)."""
    lin, ang = msg.accel.linear, msg.accel.angular
    return AccelSample(
        to_ns(msg.header.stamp), msg.header.frame_id, (lin.x, lin.y, lin.z), (ang.x, ang.y, ang.z)
    )


def body_accel_msg(
    stamp_ns: int,
    z5_mps2: float,
    roll_acc_radps2: float,
    pitch_acc_radps2: float,
    frame_id: str = DEFAULT_BODY_FRAME,
    *,
    check_finite: bool = True,
) -> AccelStamped:
    """``AccelStamped`` in road_id's convention (frame ``base_link``).

    linear.z = z5'' (m/s^2, gravity removed), angular.x = z6'', angular.y = z7'' (rad/s^2);
    the other components are 0. ValueError on NaN/Inf unless ``check_finite=False``.
    """
    z5 = scalar(z5_mps2, "z5_mps2", finite=check_finite)
    z6 = scalar(roll_acc_radps2, "roll_acc_radps2", finite=check_finite)
    z7 = scalar(pitch_acc_radps2, "pitch_acc_radps2", finite=check_finite)
    return accel_to_msg(
        AccelSample(stamp_ns, frame_id, (0.0, 0.0, z5), (z6, z7, 0.0)), check_finite=check_finite
    )


def body_accel_from_msg(msg: AccelStamped) -> tuple[int, float, float, float]:
    """Return ``(stamp_ns, z5'' m/s^2, z6'' rad/s^2, z7'' rad/s^2)`` of a ``body/accel`` message.

    The values are returned verbatim.
    """
    return to_ns(msg.header.stamp), msg.accel.linear.z, msg.accel.angular.x, msg.accel.angular.y


def accel_batch_from_msgs(msgs: Iterable[AccelStamped]) -> dict[str, np.ndarray]:
    """Stack AccelStamped messages in the given order (nothing dropped or sorted).

    Returns ``stamp_ns`` (N,) int64, ``linear`` (N, 3) m/s^2, ``angular`` (N, 3) rad/s^2,
    ``valid`` (N,) bool (all six components finite).
    """
    items: Sequence[AccelStamped] = msgs if isinstance(msgs, Sequence) else list(msgs)
    stamp = np.empty(len(items), dtype=np.int64)
    values = np.empty((len(items), 6), dtype=np.float64)
    for i, msg in enumerate(items):
        stamp[i] = to_ns(msg.header.stamp)
        lin, ang = msg.accel.linear, msg.accel.angular
        values[i] = (lin.x, lin.y, lin.z, ang.x, ang.y, ang.z)
    return {
        "stamp_ns": stamp,
        "linear": values[:, :3].copy(),
        "angular": values[:, 3:].copy(),
        "valid": np.all(np.isfinite(values), axis=1),
    }
