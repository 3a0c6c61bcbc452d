"""msg_adapters.time and .clock: exact ns <-> builtin_interfaces/Time, through CDR."""

from __future__ import annotations

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock

from msg_adapters import (
    NS_PER_S,
    clock_msg,
    clock_to_ns,
    duration_from_ns,
    from_ns,
    from_sec,
    header_stamp_ns,
    make_header,
    to_ns,
    to_sec,
)


def cdr(msg):
    return deserialize_message(serialize_message(msg), type(msg))


@pytest.mark.parametrize(
    "ns, sec, nanosec",
    [
        (0, 0, 0),
        (1, 0, 1),
        (1_500_000_000, 1, 500_000_000),
        (-1, -1, 999_999_999),  # floor split: -1 ns is 1 ns before the epoch
        (-2_000_000_000, -2, 0),
        ((2**31 - 1) * NS_PER_S + 999_999_999, 2**31 - 1, 999_999_999),
    ],
)
def test_from_ns_splits_exactly(ns, sec, nanosec):
    stamp = from_ns(ns)
    assert (stamp.sec, stamp.nanosec) == (sec, nanosec)
    back = cdr(stamp)
    assert (back.sec, back.nanosec) == (sec, nanosec)
    assert to_ns(back) == ns


def test_random_stamps_round_trip_through_cdr():
    rng = np.random.default_rng(1)
    for ns in rng.integers(-(2**62), 2**62, size=200) // 4:  # within int32 seconds
        ns = int(ns)
        assert to_ns(cdr(from_ns(ns))) == ns


def test_out_of_range_and_non_integer_rejected():
    with pytest.raises(ValueError, match="int32"):
        from_ns(2**31 * NS_PER_S)
    with pytest.raises(ValueError, match="int32"):
        from_ns(-(2**31) * NS_PER_S - 1)
    with pytest.raises(ValueError, match="stamp_ns"):
        from_ns(1.5)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="stamp_ns"):
        from_ns(True)  # type: ignore[arg-type]


def test_seconds_helpers():
    assert (from_sec(1.25).sec, from_sec(1.25).nanosec) == (1, 250_000_000)
    assert to_sec(Time(sec=3, nanosec=500_000_000)) == 3.5
    assert to_ns(from_sec(0.1)) == 100_000_000  # nearest ns, not truncated 99_999_999
    with pytest.raises(ValueError, match="non-finite"):
        from_sec(float("nan"))


def test_duration_and_header():
    d = duration_from_ns(2_000_000_001)
    assert (d.sec, d.nanosec) == (2, 1)
    header = cdr(make_header(42, "odom"))
    assert header.frame_id == "odom" and header_stamp_ns(header) == 42
    with pytest.raises(ValueError, match="frame_id"):
        make_header(0, None)  # type: ignore[arg-type]


def test_clock_round_trip():
    msg = clock_msg(123_456_789_012)
    assert isinstance(msg, Clock)
    assert (msg.clock.sec, msg.clock.nanosec) == (123, 456_789_012)
    assert clock_to_ns(cdr(msg)) == 123_456_789_012
