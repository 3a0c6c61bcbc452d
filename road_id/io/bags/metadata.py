"""A bag directory's ``metadata.yaml``, written as rosbag2 Jazzy (version 9) writes it.

rosbags' own Writer produces one file per bag and calls its distro ``rosbags``; a
split bag needs the combined form, so this module writes it from per-file figures:
``relative_file_paths`` and ``files`` (path, starting time, duration, message count per
file), and per topic its type, ``cdr``, the offered QoS list and the RIHS01
``type_description_hash``. Field order follows rosbag2's YAML emitter.
"""

from __future__ import annotations

import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from rosbags.interfaces import Qos

from road_id.errors import UserError
from road_id.io.bags.qos import metadata_qos, parse_offered_qos

METADATA_FILE = "metadata.yaml"
VERSION = 9
ROS_DISTRO = "jazzy"


@dataclass(frozen=True)
class TopicSpec:
    """One recorded topic: what a bag needs to describe and decode it."""

    name: str  #: fully qualified topic name, e.g. ``/imu/data_raw``
    msgtype: str  #: ``package/msg/Name``
    msgdef: str  #: ``ros2msg`` schema text stored in the MCAP file
    type_description_hash: str  #: ``RIHS01_<hex>``
    offered_qos_profiles: tuple[Qos, ...] = ()
    serialization_format: str = "cdr"


@dataclass
class FileStats:
    """Figures of one storage file of a bag, for ``files`` in metadata.yaml."""

    path: str  #: file name relative to the bag directory
    start_ns: int = 2**63 - 1  #: earliest message time in the file (ns since epoch)
    end_ns: int = 0  #: latest message time (ns)
    message_count: int = 0
    topic_counts: dict[str, int] = field(default_factory=dict)

    def add(self, topic: str, stamp_ns: int) -> None:
        """Account one message."""
        self.start_ns = min(self.start_ns, stamp_ns)
        self.end_ns = max(self.end_ns, stamp_ns)
        self.message_count += 1
        self.topic_counts[topic] = self.topic_counts.get(topic, 0) + 1

    @property
    def starting_ns(self) -> int:
        """Start as rosbag2 writes it: 0 for a file without messages."""
        return self.start_ns if self.message_count else 0

    @property
    def duration_ns(self) -> int:
        """Time (ns) from the first to the last message: 0 for a file without messages."""
        return self.end_ns - self.start_ns if self.message_count else 0


def split_index(path: Path | str) -> int:
    """Return the ``N`` of ``<name>_N.mcap`` (files sort by it), or -1."""
    match = re.search(r"_(\d+)\.mcap$", str(path))
    return int(match.group(1)) if match else -1


def build_metadata(
    files: Sequence[FileStats],
    topics: Sequence[TopicSpec],
    custom_data: Mapping[str, str] | None = None,
    compression_format: str = "",
    compression_mode: str = "",
) -> dict[str, Any]:
    """Build the metadata.yaml document for a bag made of ``files`` holding ``topics``."""
    counted = [f for f in files if f.message_count]
    start = min((f.start_ns for f in counted), default=0)
    end = max((f.end_ns for f in counted), default=0)
    total = sum(f.message_count for f in files)
    info: dict[str, Any] = {
        "version": VERSION,
        "storage_identifier": "mcap",
        "duration": {"nanoseconds": end - start if counted else 0},
        "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": total,
        "topics_with_message_count": [
            {
                "topic_metadata": {
                    "name": t.name,
                    "type": t.msgtype,
                    "serialization_format": t.serialization_format,
                    "offered_qos_profiles": metadata_qos(t.offered_qos_profiles),
                    "type_description_hash": t.type_description_hash,
                },
                "message_count": sum(f.topic_counts.get(t.name, 0) for f in files),
            }
            for t in topics
        ],
        "compression_format": compression_format,
        "compression_mode": compression_mode,
        "relative_file_paths": [f.path for f in files],
        "files": [
            {
                "path": f.path,
                "starting_time": {"nanoseconds_since_epoch": f.starting_ns},
                "duration": {"nanoseconds": f.duration_ns},
                "message_count": f.message_count,
            }
            for f in files
        ],
        "custom_data": dict(custom_data) if custom_data else None,
        "ros_distro": ROS_DISTRO,
    }
    return {"rosbag2_bagfile_information": info}


def write_metadata(bag_dir: Path, document: Mapping[str, Any]) -> Path:
    """Write ``metadata.yaml`` atomically (temporary file, fsync, rename)."""
    path = Path(bag_dir) / METADATA_FILE
    tmp = path.with_name(METADATA_FILE + ".tmp")
    text = yaml.safe_dump(dict(document), sort_keys=False, default_flow_style=False)
    try:
        with tmp.open("w", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        tmp.replace(path)
    except OSError:
        tmp.unlink(missing_ok=True)  # the previous metadata.yaml stays as it was
        raise
    return path


def load_metadata(bag_dir: Path) -> dict[str, Any]:
    """Load the ``rosbag2_bagfile_information`` mapping of a bag; UserError if absent or broken."""
    path = Path(bag_dir) / METADATA_FILE
    try:
        doc = yaml.safe_load(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise UserError(f"{bag_dir} is not a rosbag2 bag: no {METADATA_FILE}") from None
    except (OSError, yaml.YAMLError) as exc:
        raise UserError(f"cannot read {path}: {exc}") from None
    info = doc.get("rosbag2_bagfile_information") if isinstance(doc, dict) else None
    if not isinstance(info, dict):
        raise UserError(f"{path} has no 'rosbag2_bagfile_information' mapping")
    return info


def topics_from_metadata(info: Mapping[str, Any]) -> dict[str, dict[str, Any]]:
    """Per topic name: ``type``, ``type_description_hash``, ``qos`` (list of Qos), ``count``.

    Tolerant: used on stale metadata by recovery, so malformed entries are skipped.
    """
    out: dict[str, dict[str, Any]] = {}
    for entry in info.get("topics_with_message_count") or []:
        try:
            meta = entry["topic_metadata"]
            try:
                qos = parse_offered_qos(meta.get("offered_qos_profiles"))
            except UserError:
                qos = []
            out[str(meta["name"])] = {
                "type": str(meta["type"]),
                "type_description_hash": str(meta.get("type_description_hash") or ""),
                "qos": qos,
                "count": int(entry.get("message_count", 0)),
            }
        except (KeyError, TypeError, ValueError, AttributeError):
            continue
    return out
