"""Vehicle travel: ``nav_msgs/Odometry`` <-> (distance, speed).

Convention on road_id's ``odom`` topic (REP 105 frames):

* ``header.frame_id = "odom"``, ``child_frame_id = "base_link"``;
* ``pose.pose.position.x`` = distance travelled along the path, m. road_id drives a
  straight road, so the path is the odom x axis and x *is* the distance; y = z = 0
  and the orientation is the identity. (A real odometry source on a curved road does
  not satisfy this: integrate :func:`speed_from_odometry` instead of reading x.)
* ``twist.twist.linear.x`` = forward speed, m/s. Odometry's twist is expressed in the
  child frame (``base_link``), so linear.x is the speed along the vehicle's own x axis
  whatever the heading; this is what the road model needs (not the planar norm,
  which would also count side slip).
* covariances all zero = unknown.
"""

from __future__ import annotations

from dataclasses import dataclass

from nav_msgs.msg import Odometry

from msg_adapters._checks import integer, scalar, text
from msg_adapters.time import make_header, to_ns

DEFAULT_ODOM_FRAME = "odom"
DEFAULT_CHILD_FRAME = "base_link"

__all__ = [
    "DEFAULT_ODOM_FRAME",
    "DEFAULT_CHILD_FRAME",
    "OdometrySample",
    "odometry_to_msg",
    "odometry_from_msg",
    "speed_from_odometry",
]


@dataclass(frozen=True)
class OdometrySample:
    """Distance and forward speed at one instant.

    Attributes:
        stamp_ns: int nanoseconds.
        distance_m: distance travelled along the path (odom x), m.
        speed_mps: forward speed in the child frame, m/s (negative when reversing).
        frame_id: the fixed frame of the pose, ``odom``.
        child_frame_id: the moving frame of the twist, ``base_link``.
    """

    stamp_ns: int
    distance_m: float
    speed_mps: float
    frame_id: str = DEFAULT_ODOM_FRAME
    child_frame_id: str = DEFAULT_CHILD_FRAME

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "stamp_ns", integer(self.stamp_ns, "stamp_ns"))
        set_(self, "distance_m", scalar(self.distance_m, "distance_m", finite=False))
        set_(self, "speed_mps", scalar(self.speed_mps, "speed_mps", finite=False))
        set_(self, "frame_id", text(self.frame_id, "frame_id"))
        set_(self, "child_frame_id", text(self.child_frame_id, "child_frame_id"))


def odometry_to_msg(sample: OdometrySample, *, check_finite: bool = True) -> Odometry:
    """``nav_msgs/Odometry`` for ``sample`` (identity orientation, zero covariances).

    ValueError on a NaN/Inf distance or speed unless ``check_finite=False``.
    """
    msg = Odometry(
        header=make_header(sample.stamp_ns, sample.frame_id), child_frame_id=sample.child_frame_id
    )
    msg.pose.pose.position.x = scalar(sample.distance_m, "distance_m", finite=check_finite)
    msg.twist.twist.linear.x = scalar(sample.speed_mps, "speed_mps", finite=check_finite)
    return msg


def odometry_from_msg(msg: Odometry) -> OdometrySample:
    """Return the :class:`OdometrySample` of ``msg`` (values verbatim, frames as sent).

    Distance is the pose's x, speed the twist's linear.x.
    """
    return OdometrySample(
        stamp_ns=to_ns(msg.header.stamp),
        distance_m=msg.pose.pose.position.x,
        speed_mps=speed_from_odometry(msg),
        frame_id=msg.header.frame_id,
        child_frame_id=msg.child_frame_id,
    )


def speed_from_odometry(msg: Odometry) -> float:
    """Return the forward speed, m/s: ``twist.twist.linear.x`` (child frame, REP 105).

    Returned verbatim; it may be NaN.
    """
    return float(msg.twist.twist.linear.x)
