"""Shared helpers for the bag tests: Imu messages with distinct, checkable values."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import pytest

T0_NS = 1_700_000_000_000_000_000  # an epoch time in 2023, ns


def make_imu(i: int):
    """Imu number ``i``: stamp i ms after T0, distinct accel/gyro values, frame imu_link."""
    from sensor_msgs.msg import Imu

    msg = Imu()
    stamp = T0_NS + i * 1_000_000
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
    msg.header.frame_id = "imu_link"
    msg.linear_acceleration.x = 0.001 * i
    msg.linear_acceleration.z = 9.80665 + 0.5 * (i % 7)
    msg.angular_velocity.y = -0.25 * i
    msg.orientation_covariance[0] = -1.0
    return msg


def imu_bytes(i: int) -> bytes:
    from rclpy.serialization import serialize_message

    return serialize_message(make_imu(i))


def official_hash(msgtype: str) -> str:
    """RIHS01 hash from the interface package's own type-description JSON (share/)."""
    package, _, name = msgtype.split("/")
    for root in [*os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep), sys.prefix]:
        path = Path(root) / "share" / package / "msg" / f"{name}.json"
        if root and path.is_file():
            hashes = json.loads(path.read_text())["type_hashes"]
            return next(h["hash_string"] for h in hashes if h["type_name"] == msgtype)
    pytest.skip(f"no type description JSON for {msgtype}")


def odom_bytes(i: int) -> bytes:
    from nav_msgs.msg import Odometry
    from rclpy.serialization import serialize_message

    msg = Odometry()
    msg.pose.pose.position.x = 0.5 * i
    return serialize_message(msg)


def write_drive(path: Path, n: int, **kwargs) -> list[tuple[str, str, int, bytes]]:
    """N Imu at 1 kHz plus Odometry at 100 Hz; chunks closed every 100 Imu messages.

    Returns every message as read back.
    """
    from road_id.io.bags import BagWriter, read_messages

    with BagWriter(path, chunk_interval_s=0, **kwargs) as writer:
        writer.add_topic("/imu/data_raw", "sensor_msgs/msg/Imu")
        writer.add_topic("/odom", "nav_msgs/msg/Odometry")
        for i in range(n):
            stamp = T0_NS + i * 1_000_000
            writer.write("/imu/data_raw", stamp, imu_bytes(i))
            if i % 10 == 0:
                writer.write("/odom", stamp, odom_bytes(i // 10))
            if i % 100 == 99:
                writer.flush()
    return list(read_messages(path))


@pytest.fixture
def bag_path(tmp_path: Path) -> Path:
    """Return a not-yet-existing bag directory."""
    return tmp_path / "drive"
