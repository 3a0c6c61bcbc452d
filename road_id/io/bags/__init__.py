"""rosbag2 MCAP bags without ROS: write, read, summarise and recover.

Built on ``rosbags`` (records, CDR-agnostic) and ``mcap`` (recovery's stream reader).
Only :func:`deserialize` and :func:`read_topic_arrays` touch rclpy (its serialization
module, imported when called).
"""
from road_id.io.bags.drive import read_topic_arrays
from road_id.io.bags.metadata import FileStats, TopicSpec
from road_id.io.bags.msgtypes import message_definition, normalize_msgtype, resolve_msg_class
from road_id.io.bags.reader import BagInfo, TopicInfo, bag_info, deserialize, read_messages
from road_id.io.bags.recover import FileReport, RecoveryReport, recover_bag
from road_id.io.bags.writer import BagWriter, WriteSummary

__all__ = [
    "BagInfo", "BagWriter", "FileReport", "FileStats", "RecoveryReport", "TopicInfo",
    "TopicSpec", "WriteSummary", "bag_info", "deserialize", "message_definition",
    "normalize_msgtype", "read_messages", "read_topic_arrays", "recover_bag",
    "resolve_msg_class",
]
