"""Load one topic of a recorded drive for offline work (``road-id identify BAG``, reports).

Messages are decoded into rclpy's generated classes (``sensor_msgs.msg.Imu`` ...), which
``msg_adapters`` converts to numpy. rclpy is imported on first use only (its
serialization functions need no ``rclpy.init``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from road_id.io.bags.msgtypes import resolve_msg_class
from road_id.io.bags.reader import read_messages


def read_topic_arrays(bag_dir: str | Path, topic: str) -> list[tuple[int, Any]]:
    """Every message of ``topic`` as ``(stamp_ns, msg)``, in bag order.

    ``stamp_ns`` is the bag's log time (the recorder's receive time, ns since epoch; the
    message's own ``header.stamp`` is in ``msg``). ``topic`` is the name as recorded,
    with or without the leading ``/``. UserError when the bag or the topic is missing.
    """
    from rclpy.serialization import deserialize_message

    name = topic if topic.startswith("/") else "/" + topic
    out: list[tuple[int, Any]] = []
    classes: dict[str, type[Any]] = {}
    for _, msgtype, stamp, raw in read_messages(bag_dir, topics=[name]):
        cls = classes.get(msgtype) or classes.setdefault(msgtype, resolve_msg_class(msgtype))
        out.append((stamp, deserialize_message(raw, cls)))
    return out
