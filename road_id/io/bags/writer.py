"""Write rosbag2 MCAP bags from serialized (CDR) messages, split by duration or size.

The records are rosbags' (``rosbags.rosbag2.Writer`` with the MCAP storage plugin,
format version 9); this module adds what rosbag2's recorder does on top:

* files named ``<bag>_0.mcap``, ``<bag>_1.mcap`` ... in the bag directory, a new one
  started when the current file spans ``max_duration_s`` or reaches ``max_size_bytes``;
* one combined ``metadata.yaml`` (see :mod:`road_id.io.bags.metadata`), rewritten at every
  split and on close, so a crash leaves a readable bag of every completed file;
* optional zstd compression of MCAP chunks (rosbag2's storage-level compression, so
  ``compression_mode`` stays empty in metadata.yaml, as rosbag2 writes it);
* crash safety: rosbags keeps up to 1 MiB of messages in an open chunk; every
  ``chunk_interval_s`` of wall time the chunk is closed and the file flushed, so
  ``road-id bag recover`` loses at most that much after a crash.

rosbags names the storage file after the directory it is given. Each file is
therefore opened as a one-file rosbags bag ``<bag>/<bag>_N/`` and its MCAP file moved
into the bag directory at once (the open handle keeps writing to it).
"""
from __future__ import annotations

import os
import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any

from rosbags.interfaces import Connection, Qos
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
from rosbags.rosbag2.errors import WriterError

from road_id.io.bags.metadata import FileStats, TopicSpec, build_metadata, write_metadata
from road_id.io.bags.msgtypes import message_definition, normalize_msgtype
from road_id.io.bags.qos import parse_offered_qos
from road_id.errors import UserError

COMPRESSIONS = ("none", "zstd")


class StorageFile:
    """One MCAP file of a bag, written through rosbags' Writer (format version 9).

    Used by :class:`BagWriter` and by recovery. ``compression`` is ``'none'`` or ``'zstd'``
    (chunk compression).
    """

    def __init__(self, bag_dir: Path, stem: str, compression: str = "none") -> None:
        self.path = bag_dir / f"{stem}.mcap"
        if self.path.exists():
            raise UserError(f"{self.path} exists already; not overwriting")
        self.stats = FileStats(self.path.name)
        self._connections: dict[str, Connection] = {}
        self._writer = Writer(bag_dir / stem, version=9, storage_plugin=StoragePlugin.MCAP)
        if compression == "zstd":
            self._writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        self._writer.open()
        storage = self._writer.storage
        assert storage is not None
        os.replace(storage.path, self.path)
        # rosbags writes a one-file metadata.yaml on close; keep it out of the bag.
        self._writer.metapath = bag_dir / f".{stem}.metadata.yaml"
        (bag_dir / stem).rmdir()

    def add(self, spec: TopicSpec) -> None:
        """Declare a topic (schema and channel records)."""
        if spec.name in self._connections:
            return
        self._connections[spec.name] = self._writer.add_connection(
            spec.name, spec.msgtype, msgdef=spec.msgdef, rihs01=spec.type_description_hash,
            serialization_format=spec.serialization_format,
            offered_qos_profiles=list(spec.offered_qos_profiles))

    def write(self, topic: str, stamp_ns: int, data: bytes | memoryview) -> None:
        """Append one serialized message with its log time (ns since epoch)."""
        self._writer.write(self._connections[topic], stamp_ns, data)
        self.stats.add(topic, stamp_ns)

    def size_bytes(self) -> int:
        """Bytes written so far, the open chunk included (uncompressed)."""
        storage: Any = self._writer.storage
        try:
            return int(storage.bio.tell() + storage.chunk.bio.tell())
        except AttributeError:  # another rosbags layout: count the file only
            return self.path.stat().st_size

    def flush(self) -> None:
        """Close the open chunk (if it holds messages) and push the file to the OS.

        Relies on rosbags' ``McapWriter.close_chunk``; without it the file is only flushed.
        """
        storage: Any = self._writer.storage
        if storage is None:
            return
        chunk = getattr(storage, "chunk", None)
        if chunk is not None and getattr(chunk, "msgs", None) and hasattr(storage, "close_chunk"):
            storage.close_chunk()
        bio = getattr(storage, "bio", None)
        if bio is not None:
            bio.flush()

    def close(self) -> FileStats:
        """Write the summary and footer; return the file's figures."""
        try:
            self._writer.close()
        finally:
            self._writer.metapath.unlink(missing_ok=True)
        return self.stats

    def abort(self) -> None:
        """Close the handle without a summary (the file then needs recovery)."""
        self._writer.abort()


@dataclass(frozen=True)
class WriteSummary:
    """What a closed :class:`BagWriter` wrote."""

    path: Path
    files: tuple[str, ...]
    topic_counts: Mapping[str, int]
    message_count: int


class BagWriter:
    """A new rosbag2 MCAP bag directory, written message by message.

    Args:
        bag_dir: directory to create; an existing path is refused (UserError).
        max_duration_s: start a new file once the current one spans this long (s); 0 = never.
        max_size_bytes: start a new file once the current one holds this many bytes; 0 = never.
        compression: ``'none'`` or ``'zstd'`` (MCAP chunk compression).
        chunk_interval_s: wall-clock interval (s) after which the open chunk is written out;
            it bounds what a crash can lose. 0 leaves chunking to rosbags (1 MiB chunks).
        custom_data: string pairs for metadata.yaml's ``custom_data``.

    Use as a context manager, or call :meth:`open` and :meth:`close`. ``close`` always
    leaves a valid bag with metadata.yaml, also when the ``with`` block raised. Methods
    are serialised by a lock, so executor threads may share one writer.
    """

    def __init__(self, bag_dir: str | Path, *, max_duration_s: float = 0.0,
                 max_size_bytes: int = 0, compression: str = "none",
                 chunk_interval_s: float = 1.0,
                 custom_data: Mapping[str, str] | None = None) -> None:
        self.path = Path(bag_dir)
        if not self.path.name:
            raise UserError(f"invalid bag directory {str(bag_dir)!r}")
        if not (max_duration_s >= 0):
            raise UserError(f"max_duration_s must be >= 0 (0 = no split), got {max_duration_s}")
        if not (max_size_bytes >= 0):
            raise UserError(f"max_size_bytes must be >= 0 (0 = no split), got {max_size_bytes}")
        if compression not in COMPRESSIONS:
            raise UserError(f"compression must be one of {', '.join(COMPRESSIONS)}, "
                            f"got {compression!r}")
        if not (chunk_interval_s >= 0):
            raise UserError(f"chunk_interval_s must be >= 0, got {chunk_interval_s}")
        if custom_data and not all(isinstance(k, str) and isinstance(v, str)
                                   for k, v in custom_data.items()):
            raise UserError("custom_data keys and values must be strings")
        self.max_duration_ns = int(round(max_duration_s * 1e9))
        self.max_size_bytes = int(max_size_bytes)
        self.compression = compression
        self.chunk_interval_s = float(chunk_interval_s)
        self.custom_data = dict(custom_data or {})
        self._topics: dict[str, TopicSpec] = {}
        self._done: list[FileStats] = []
        self._current: StorageFile | None = None
        self._closed = False
        self._last_flush = time.monotonic()
        self._lock = threading.RLock()

    # ------------------------------------------------------------------ lifecycle
    def open(self) -> BagWriter:
        """Create the bag directory and its first file."""
        with self._lock:
            if self._current is not None or self._closed:
                raise UserError(f"bag {self.path} was already opened")
            if self.path.exists() or self.path.is_symlink():
                raise UserError(f"{self.path} exists already; refusing to overwrite a bag "
                                "(choose another output directory)")
            try:
                self.path.mkdir(parents=True)
            except OSError as exc:
                raise UserError(f"cannot create bag directory {self.path}: {exc}") from None
            self._current = self._new_file(0)
            self._write_metadata()
        return self

    def close(self) -> WriteSummary:
        """Finish the current file and write the final metadata.yaml. Idempotent."""
        with self._lock:
            if not self._closed and self._current is not None:
                current, self._current = self._current, None
                try:
                    self._done.append(current.close())
                finally:
                    self._closed = True
                    self._write_metadata()
            self._closed = True
            return self._summary()

    def __enter__(self) -> BagWriter:
        return self.open()

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    # ------------------------------------------------------------------ topics and messages
    def add_topic(self, topic: str, msgtype: str,
                  offered_qos_profiles: str | Sequence[Qos] | None = None,
                  type_description_hash: str | None = None) -> TopicSpec:
        """Declare a topic before writing to it.

        Args:
            topic: topic name as it should appear in the bag (``/imu/data_raw``).
            msgtype: ``package/msg/Name``; its definition comes from the Jazzy typestore
                (or the interface package's .msg file).
            offered_qos_profiles: the publishers' QoS, as rosbag2's YAML string or a list of
                rosbags ``Qos``; empty when unknown.
            type_description_hash: RIHS01 hash reported by the graph; by default the
                typestore's.

        Adding the same topic with the same type again returns the existing spec.
        """
        msgtype = normalize_msgtype(msgtype)
        if not isinstance(topic, str) or not topic:
            raise UserError(f"invalid topic name {topic!r}")
        qos = tuple(parse_offered_qos(offered_qos_profiles))
        with self._lock:
            self._require_open()
            if (have := self._topics.get(topic)) is not None:
                if have.msgtype != msgtype:
                    raise UserError(f"topic {topic} is already recorded as {have.msgtype}, "
                                    f"cannot add it again as {msgtype}")
                return have
            msgdef, rihs01 = message_definition(msgtype)
            spec = TopicSpec(topic, msgtype, msgdef, type_description_hash or rihs01, qos)
            assert self._current is not None
            self._current.add(spec)
            self._topics[topic] = spec
            self._write_metadata()
            return spec

    def write(self, topic: str, stamp_ns: int, data: bytes | bytearray | memoryview) -> None:
        """Append one serialized (CDR) message of a declared topic, logged at ``stamp_ns``."""
        with self._lock:
            self._require_open()
            if topic not in self._topics:
                raise UserError(f"topic {topic} was not added to bag {self.path}")
            current = self._current
            assert current is not None
            if current.stats.message_count and self._split_due(current, stamp_ns):
                current = self._split()
            current.write(topic, int(stamp_ns), bytes(data) if isinstance(data, bytearray)
                          else data)
            if self.chunk_interval_s and time.monotonic() - self._last_flush >= self.chunk_interval_s:
                current.flush()
                self._last_flush = time.monotonic()

    def flush(self) -> None:
        """Write the open chunk out now (see ``chunk_interval_s``)."""
        with self._lock:
            if self._current is not None:
                self._current.flush()
                self._last_flush = time.monotonic()

    # ------------------------------------------------------------------ state
    @property
    def topics(self) -> dict[str, TopicSpec]:
        """Declared topics by name."""
        return dict(self._topics)

    @property
    def topic_counts(self) -> dict[str, int]:
        """Messages written so far per topic (every declared topic listed)."""
        with self._lock:
            counts = {name: 0 for name in self._topics}
            files = self._done + ([self._current.stats] if self._current else [])
            for stats in files:
                for name, n in stats.topic_counts.items():
                    counts[name] += n
            return counts

    @property
    def message_count(self) -> int:
        return sum(self.topic_counts.values())

    @property
    def files(self) -> list[str]:
        """File names so far, the open one last."""
        return [f.path for f in self._done] + ([self._current.stats.path] if self._current else [])

    # ------------------------------------------------------------------ internals
    def _require_open(self) -> None:
        if self._closed:
            raise UserError(f"bag {self.path} is closed")
        if self._current is None:
            raise UserError(f"bag {self.path} is not open (call open() or use 'with')")

    def _new_file(self, index: int) -> StorageFile:
        try:
            file = StorageFile(self.path, f"{self.path.name}_{index}", self.compression)
        except WriterError as exc:
            raise UserError(f"cannot start file {index} of bag {self.path}: {exc}") from None
        for spec in self._topics.values():
            file.add(spec)
        return file

    def _split_due(self, current: StorageFile, stamp_ns: int) -> bool:
        if self.max_duration_ns and stamp_ns - current.stats.start_ns >= self.max_duration_ns:
            return True
        return bool(self.max_size_bytes) and current.size_bytes() >= self.max_size_bytes

    def _split(self) -> StorageFile:
        assert self._current is not None
        self._done.append(self._current.close())
        self._current = None
        self._current = self._new_file(len(self._done))
        self._write_metadata()
        return self._current

    def _write_metadata(self) -> None:
        # Only closed files are listed: every listed file is then readable at any moment.
        write_metadata(self.path, build_metadata(self._done, list(self._topics.values()),
                                                 self.custom_data))

    def _summary(self) -> WriteSummary:
        counts = self.topic_counts
        return WriteSummary(self.path, tuple(f.path for f in self._done), counts,
                            sum(counts.values()))
