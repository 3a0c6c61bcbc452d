"""rosbag2 MCAP bags without ROS: write, read, summarise and recover.

Written and read through the public APIs of ``mcap`` (MCAP files, chunk CRCs checked on
read) and ``rosbags`` (message definitions, QoS, sqlite3 bags). Only :func:`deserialize`
and :func:`read_topic_arrays` touch rclpy (its serialization module, imported when called).
"""

from road_id.io.bags.chunks import ChunkDamage
from road_id.io.bags.drive import read_topic_arrays
from road_id.io.bags.metadata import FileStats, TopicSpec
from road_id.io.bags.msgtypes import message_definition, normalize_msgtype, resolve_msg_class
from road_id.io.bags.reader import (
    BagInfo,
    TopicInfo,
    bag_info,
    deserialize,
    log_damage,
    read_messages,
)
from road_id.io.bags.recover import FileReport, RecoveryReport, recover_bag
from road_id.io.bags.writer import BagWriteError, BagWriter, WriteSummary

__all__ = [
    "BagInfo",
    "BagWriteError",
    "BagWriter",
    "ChunkDamage",
    "FileReport",
    "FileStats",
    "RecoveryReport",
    "TopicInfo",
    "TopicSpec",
    "WriteSummary",
    "bag_info",
    "deserialize",
    "log_damage",
    "message_definition",
    "normalize_msgtype",
    "read_messages",
    "read_topic_arrays",
    "recover_bag",
    "resolve_msg_class",
]
