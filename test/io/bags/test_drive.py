"""read_topic_arrays and read_messages: decoded messages of one topic, merged time order."""

from __future__ import annotations

from pathlib import Path

import pytest

from road_id.errors import UserError
from road_id.io.bags import BagWriter, bag_info, read_messages, read_topic_arrays

from .conftest import T0_NS, imu_bytes, make_imu


def _two_topics(path: Path) -> None:
    from rclpy.serialization import serialize_message
    from std_msgs.msg import String

    with BagWriter(path) as writer:
        writer.add_topic("/imu/data_raw", "sensor_msgs/msg/Imu")
        writer.add_topic("/note", "std_msgs/msg/String")
        for i in range(50):
            writer.write("/imu/data_raw", T0_NS + 2 * i * 1_000_000, imu_bytes(i))
            # written late but stamped between Imu samples: the reader must merge by time
            writer.write(
                "/note", T0_NS + (2 * i - 1) * 1_000_000, serialize_message(String(data=f"n{i}"))
            )


def test_read_topic_arrays_decodes_rclpy_messages(bag_path: Path) -> None:
    _two_topics(bag_path)
    rows = read_topic_arrays(bag_path, "imu/data_raw")  # leading '/' optional
    assert [stamp for stamp, _ in rows] == [T0_NS + 2 * i * 1_000_000 for i in range(50)]
    assert [msg for _, msg in rows] == [make_imu(i) for i in range(50)]
    assert type(rows[0][1]).__module__.startswith("sensor_msgs.msg")
    notes = read_topic_arrays(bag_path, "/note")
    assert [m.data for _, m in notes] == [f"n{i}" for i in range(50)]


def test_messages_come_in_log_time_order_across_topics(bag_path: Path) -> None:
    _two_topics(bag_path)
    rows = list(read_messages(bag_path))
    assert len(rows) == 100
    stamps = [stamp for _, _, stamp, _ in rows]
    assert stamps == sorted(stamps)
    assert [t for t, *_ in rows[:4]] == ["/note", "/imu/data_raw", "/note", "/imu/data_raw"]
    info = bag_info(bag_path)
    assert {t.name: t.message_count for t in info.topics} == {"/imu/data_raw": 50, "/note": 50}
    assert info.start_ns == T0_NS - 1_000_000 and info.end_ns == T0_NS + 98_000_000
    assert info.duration_s == pytest.approx(0.099)


def test_missing_topic_or_bag_is_a_user_error(bag_path: Path, tmp_path: Path) -> None:
    _two_topics(bag_path)
    with pytest.raises(UserError, match=r"no topic /odom; it has: /imu/data_raw, /note"):
        read_topic_arrays(bag_path, "odom")
    with pytest.raises(UserError, match="not a bag directory"):
        read_topic_arrays(tmp_path / "nowhere", "odom")
