"""One MCAP storage file of a rosbag2 bag, written through the public ``mcap`` Writer.

What goes into the file is what rosbag2's MCAP storage plugin (Jazzy) writes:

* header profile ``ros2``;
* per message type a schema named ``package/msg/Name``, encoding ``ros2msg``, holding the
  concatenated definition text;
* per topic a channel with message encoding ``cdr`` and the metadata
  ``offered_qos_profiles`` (the YAML string) and ``topic_type_hash`` (RIHS01);
* messages with ``log_time`` = ``publish_time`` = the receive time (ns since epoch),
  ``sequence`` 0;
* on close a metadata record ``rosbag2`` with ``ROS_DISTRO`` (and, as rosbags writes it,
  this file's ``serialized_metadata``), then the summary (schemas, channels, statistics,
  chunk indexes) and the footer.

Unlike rosbag2's default (``noChunkCRC``), every chunk carries the CRC-32 of its
uncompressed records, so readers can tell a damaged chunk from a good one
(:mod:`road_id.io.bags.chunks`). Chunks are closed by this class, not by mcap's size rule:
when the open chunk holds ``chunk_size`` bytes of messages, and on :meth:`flush`. A
closed chunk is a complete record in the file, so a crash loses only the open chunk.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any, BinaryIO

import yaml
from mcap.writer import LIBRARY_IDENTIFIER, CompressionType, Writer

from road_id.errors import UserError
from road_id.io.bags.metadata import ROS_DISTRO, FileStats, TopicSpec, build_metadata
from road_id.io.bags.qos import dump_offered_qos

COMPRESSIONS = ("none", "zstd")
CHUNK_SIZE_BYTES = 1024 * 1024  #: close the open chunk once it holds this much (bytes)
#: Bytes a message record adds to its payload: opcode 1, length 8, channel 2,
#: sequence 4, log and publish time 8 each.
MESSAGE_RECORD_OVERHEAD = 31
_NO_AUTO_CHUNKING = 2**62  #: mcap's own size rule is never reached: this class decides
LIBRARY = f"road_id ({LIBRARY_IDENTIFIER})"


def _create(path: Path) -> BinaryIO:
    """Create a new file open for writing; FileExistsError when it exists."""
    return path.open("xb")


class StorageFile:
    """A new MCAP file ``<bag_dir>/<stem>.mcap`` (refused if it exists).

    ``compression`` is ``'none'`` or ``'zstd'`` (chunk compression). ``OSError`` from the
    file system (a full disk) propagates from every method; the caller decides.
    """

    def __init__(
        self,
        bag_dir: Path,
        stem: str,
        compression: str = "none",
        chunk_size: int = CHUNK_SIZE_BYTES,
    ) -> None:
        if compression not in COMPRESSIONS:
            raise UserError(
                f"compression must be one of {', '.join(COMPRESSIONS)}, got {compression!r}"
            )
        self.path = Path(bag_dir) / f"{stem}.mcap"
        try:
            self._fh = _create(self.path)
        except FileExistsError:
            raise UserError(f"{self.path} exists already; not overwriting") from None
        self.stats = FileStats(self.path.name)
        self.chunk_size = max(1, int(chunk_size))
        self._specs: dict[str, TopicSpec] = {}
        self._schema_ids: dict[str, int] = {}
        self._channel_ids: dict[str, int] = {}
        self._pending = 0  # message bytes in the open chunk
        self._open = True
        self._writer = Writer(
            self._fh,
            chunk_size=_NO_AUTO_CHUNKING,
            compression=CompressionType.ZSTD if compression == "zstd" else CompressionType.NONE,
            enable_crcs=True,
        )
        self._writer.start(profile="ros2", library=LIBRARY)

    def add(self, spec: TopicSpec) -> None:
        """Declare a topic (its schema and channel records); a known topic is ignored."""
        if spec.name in self._channel_ids:
            return
        schema_id = self._schema_ids.get(spec.msgtype)
        if schema_id is None:
            schema_id = self._writer.register_schema(
                spec.msgtype, "ros2msg", spec.msgdef.encode("utf-8")
            )
            self._schema_ids[spec.msgtype] = schema_id
        metadata = {
            "offered_qos_profiles": dump_offered_qos(spec.offered_qos_profiles),
            "topic_type_hash": spec.type_description_hash,
        }
        self._channel_ids[spec.name] = self._writer.register_channel(
            spec.name, spec.serialization_format, schema_id, metadata
        )
        self._specs[spec.name] = spec

    def write(self, topic: str, stamp_ns: int, data: bytes | memoryview) -> None:
        """Append one serialized message with its log time (ns since epoch)."""
        self._writer.add_message(
            self._channel_ids[topic], int(stamp_ns), data, publish_time=int(stamp_ns), sequence=0
        )
        self.stats.add(topic, int(stamp_ns))
        self._pending += len(data) + MESSAGE_RECORD_OVERHEAD
        if self._pending >= self.chunk_size:
            self.flush()

    @property
    def pending_bytes(self) -> int:
        """Message bytes in the open chunk (lost if the process dies now)."""
        return self._pending

    def size_bytes(self) -> int:
        """Bytes in the file plus the open chunk's messages (uncompressed)."""
        return self._fh.tell() + self._pending

    def flush(self) -> None:
        """Close the open chunk (when it holds messages) and hand the file to the OS."""
        self._writer.flush()
        self._pending = 0

    def close(self, custom_data: Mapping[str, str] | None = None) -> FileStats:
        """Write the metadata record, summary and footer; fsync; return the file's figures."""
        self._writer.add_metadata(
            "rosbag2",
            {
                "serialized_metadata": self._serialized_metadata(custom_data),
                "ROS_DISTRO": ROS_DISTRO,
            },
        )
        self._writer.finish()
        self._fh.flush()
        os.fsync(self._fh.fileno())
        self._open = False
        self._fh.close()
        return self.stats

    def abort(self) -> None:
        """Drop the handle without a summary (what is on disk then needs recovery)."""
        self._open = False
        try:
            self._fh.close()
        except OSError:
            pass  # the buffered tail could not be written (full disk): it is lost either way

    def _serialized_metadata(self, custom_data: Mapping[str, str] | None) -> str:
        info = build_metadata([self.stats], list(self._specs.values()), custom_data)
        doc: dict[str, Any] = info["rosbag2_bagfile_information"]
        return yaml.safe_dump(doc, sort_keys=False, default_flow_style=False)
