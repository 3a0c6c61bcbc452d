"""msg_adapters.accel and .odometry: road_id's conventions and round trips through CDR."""

from __future__ import annotations

import numpy as np
import pytest
from nav_msgs.msg import Odometry
from rclpy.serialization import deserialize_message, serialize_message

from msg_adapters import (
    AccelSample,
    OdometrySample,
    accel_batch_from_msgs,
    accel_from_msg,
    accel_to_msg,
    body_accel_from_msg,
    body_accel_msg,
    odometry_from_msg,
    odometry_to_msg,
    speed_from_odometry,
)


def cdr(msg):
    return deserialize_message(serialize_message(msg), type(msg))


def test_body_accel_convention():
    msg = cdr(
        body_accel_msg(2_000_000_000, z5_mps2=0.35, roll_acc_radps2=-1.2, pitch_acc_radps2=0.7)
    )
    assert msg.header.frame_id == "base_link"
    assert msg.accel.linear.z == 0.35
    assert msg.accel.angular.x == -1.2 and msg.accel.angular.y == 0.7
    assert (msg.accel.linear.x, msg.accel.linear.y, msg.accel.angular.z) == (0.0, 0.0, 0.0)
    assert body_accel_from_msg(msg) == (2_000_000_000, 0.35, -1.2, 0.7)


def test_accel_round_trip_and_batch():
    samples = [
        AccelSample(10 * i, "base_link", [0.1, 0.2, 0.3 * i], [0.4 * i, 0.5, 0.6])
        for i in range(4)
    ]
    msgs = [cdr(accel_to_msg(s)) for s in samples]
    for s, m in zip(samples, msgs):
        back = accel_from_msg(m)
        assert back.stamp_ns == s.stamp_ns and back.frame_id == "base_link"
        np.testing.assert_array_equal(back.linear_mps2, s.linear_mps2)
        np.testing.assert_array_equal(back.angular_radps2, s.angular_radps2)
    batch = accel_batch_from_msgs(msgs)
    np.testing.assert_array_equal(batch["stamp_ns"], [0, 10, 20, 30])
    np.testing.assert_array_equal(batch["linear"][:, 2], [0.0, 0.3, 0.6, 0.3 * 3])
    np.testing.assert_array_equal(batch["angular"][:, 0], [0.0, 0.4, 0.8, 0.4 * 3])
    assert batch["valid"].all()


def test_accel_refuses_nan_unless_asked():
    with pytest.raises(ValueError, match="z5_mps2"):
        body_accel_msg(0, float("nan"), 0.0, 0.0)
    msg = body_accel_msg(0, float("nan"), 0.0, 0.0, check_finite=False)
    assert not accel_batch_from_msgs([msg])["valid"][0]


def test_odometry_frames_and_values():
    msg = cdr(
        odometry_to_msg(OdometrySample(stamp_ns=3_000_000_001, distance_m=1234.5, speed_mps=22.2))
    )
    assert isinstance(msg, Odometry)
    assert msg.header.frame_id == "odom" and msg.child_frame_id == "base_link"
    assert msg.pose.pose.position.x == 1234.5 and msg.twist.twist.linear.x == 22.2
    assert (msg.pose.pose.position.y, msg.pose.pose.position.z) == (0.0, 0.0)
    assert msg.pose.pose.orientation.w == 1.0
    back = odometry_from_msg(msg)
    assert back == OdometrySample(3_000_000_001, 1234.5, 22.2, "odom", "base_link")


def test_speed_is_forward_component_not_planar_norm():
    msg = odometry_to_msg(OdometrySample(0, 0.0, 20.0))
    msg.twist.twist.linear.y = 3.0  # side slip in the child frame must not count as forward speed
    assert speed_from_odometry(cdr(msg)) == 20.0
    msg.twist.twist.linear.x = -1.5  # reversing
    assert speed_from_odometry(msg) == -1.5


def test_odometry_refuses_nan():
    with pytest.raises(ValueError, match="speed_mps"):
        odometry_to_msg(OdometrySample(0, 1.0, float("nan")))
    with pytest.raises(ValueError, match="distance_m"):
        odometry_to_msg(OdometrySample(0, float("inf"), 1.0))
