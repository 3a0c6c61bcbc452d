"""Time stamps: ``builtin_interfaces/Time`` <-> integer nanoseconds and float seconds.

All stamps inside road_id are integer nanoseconds (``int``) since the clock's epoch
(ROS time: wall clock, or simulated time published on ``/clock``). Integer
nanoseconds are exact; float seconds lose nanosecond resolution after about
104 days of epoch time, so use them only for display and arithmetic on short spans.
"""

from __future__ import annotations

from typing import Any

from builtin_interfaces.msg import Duration, Time
from std_msgs.msg import Header

from msg_adapters._checks import integer, scalar, text

NS_PER_S = 1_000_000_000
_INT32_MIN = -(2**31)
_INT32_MAX = 2**31 - 1

__all__ = [
    "NS_PER_S",
    "to_ns",
    "from_ns",
    "to_sec",
    "from_sec",
    "duration_from_ns",
    "make_header",
    "header_stamp_ns",
]


def to_ns(stamp: Any) -> int:
    """Return the nanoseconds (int) of a ``builtin_interfaces/Time`` or ``Duration``.

    Anything with ``sec`` and ``nanosec`` works.
    """
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def _split(ns: int) -> tuple[int, int]:
    sec, nanosec = divmod(ns, NS_PER_S)  # floor division keeps 0 <= nanosec < 1e9 for negative ns
    if not _INT32_MIN <= sec <= _INT32_MAX:
        raise ValueError(
            f"stamp {ns} ns: seconds {sec} outside the int32 range of builtin_interfaces/Time"
        )
    return sec, nanosec


def from_ns(ns: int) -> Time:
    """Build the ``builtin_interfaces/Time`` for ``ns`` nanoseconds (int).

    Negative times are allowed: sec < 0, 0 <= nanosec < 1e9.

    Raises ValueError for a non-integer or when the seconds do not fit int32.
    """
    sec, nanosec = _split(integer(ns, "stamp_ns"))
    return Time(sec=sec, nanosec=nanosec)


def duration_from_ns(ns: int) -> Duration:
    """Build the ``builtin_interfaces/Duration`` for ``ns`` nanoseconds (int).

    Same rules as :func:`from_ns`.
    """
    sec, nanosec = _split(integer(ns, "duration_ns"))
    return Duration(sec=sec, nanosec=nanosec)


def to_sec(stamp: Any) -> float:
    """Seconds (float) of a ``builtin_interfaces/Time`` or ``Duration``."""
    return to_ns(stamp) / NS_PER_S


def from_sec(seconds: float) -> Time:
    """``builtin_interfaces/Time`` for ``seconds`` (float, rounded to the nearest nanosecond).

    Raises ValueError for NaN/Inf or out-of-range values.
    """
    value = scalar(seconds, "seconds")
    return from_ns(round(value * NS_PER_S))


def make_header(stamp_ns: int, frame_id: str) -> Header:
    """``std_msgs/Header`` with stamp ``stamp_ns`` (int ns) and ``frame_id`` (a TF frame name)."""
    return Header(stamp=from_ns(stamp_ns), frame_id=text(frame_id, "frame_id"))


def header_stamp_ns(header: Header) -> int:
    """Stamp of a ``std_msgs/Header`` in nanoseconds (int)."""
    return to_ns(header.stamp)
