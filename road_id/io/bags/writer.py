"""Write rosbag2 MCAP bags from serialized (CDR) messages, split by duration or size.

Each file is a :class:`~road_id.io.bags.storage.StorageFile` (the public ``mcap`` Writer,
records as rosbag2's MCAP plugin writes them, chunk CRCs on); this module adds what
rosbag2's recorder does on top:

* files named ``<bag>_0.mcap``, ``<bag>_1.mcap`` ... in the bag directory, a new one
  started when the current file spans ``max_duration_s`` or reaches ``max_size_bytes``;
* one combined ``metadata.yaml`` (see :mod:`road_id.io.bags.metadata`), rewritten at every
  split and on close, listing only closed files, so a crash leaves a readable bag of
  every completed file;
* optional zstd compression of MCAP chunks (rosbag2's storage-level compression, so
  ``compression_mode`` stays empty in metadata.yaml, as rosbag2 writes it);
* crash safety: the open chunk is closed once it holds ``chunk_size_bytes`` and, every
  ``chunk_interval_s`` of wall time, by :meth:`BagWriter.write` or by a caller's timer
  through :meth:`BagWriter.flush_if_due`, so a crash loses at most that much;
* a failing file system (full disk, I/O error) ends the bag with :class:`BagWriteError`
  naming the complete files and the incomplete one; later calls raise it again.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType

from rosbags.interfaces import Qos

from road_id.errors import UserError
from road_id.io.bags.metadata import FileStats, TopicSpec, build_metadata, write_metadata
from road_id.io.bags.msgtypes import message_definition, normalize_msgtype
from road_id.io.bags.qos import parse_offered_qos
from road_id.io.bags.storage import CHUNK_SIZE_BYTES, COMPRESSIONS, StorageFile


class BagWriteError(UserError):
    """The file system refused a write (full disk, I/O error): the recording ended."""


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
            it bounds what a crash can lose. 0 = only by size.
        chunk_size_bytes: close the open chunk once its messages hold this many bytes.
        custom_data: string pairs for metadata.yaml's ``custom_data``.

    Use as a context manager, or call :meth:`open` and :meth:`close`. ``close`` always
    leaves a valid bag with metadata.yaml, also when the ``with`` block raised (unless the
    file system itself fails: :class:`BagWriteError`). Methods are serialised by a lock,
    so executor threads may share one writer.
    """

    def __init__(
        self,
        bag_dir: str | Path,
        *,
        max_duration_s: float = 0.0,
        max_size_bytes: int = 0,
        compression: str = "none",
        chunk_interval_s: float = 1.0,
        chunk_size_bytes: int = CHUNK_SIZE_BYTES,
        custom_data: Mapping[str, str] | None = None,
    ) -> None:
        self.path = Path(bag_dir)
        if not self.path.name:
            raise UserError(f"invalid bag directory {str(bag_dir)!r}")
        if not (max_duration_s >= 0):
            raise UserError(f"max_duration_s must be >= 0 (0 = no split), got {max_duration_s}")
        if not (max_size_bytes >= 0):
            raise UserError(f"max_size_bytes must be >= 0 (0 = no split), got {max_size_bytes}")
        if compression not in COMPRESSIONS:
            raise UserError(
                f"compression must be one of {', '.join(COMPRESSIONS)}, got {compression!r}"
            )
        if not (chunk_interval_s >= 0):
            raise UserError(f"chunk_interval_s must be >= 0, got {chunk_interval_s}")
        if not (chunk_size_bytes >= 1):
            raise UserError(f"chunk_size_bytes must be >= 1, got {chunk_size_bytes}")
        if custom_data and not all(
            isinstance(k, str) and isinstance(v, str) for k, v in custom_data.items()
        ):
            raise UserError("custom_data keys and values must be strings")
        self.max_duration_ns = int(round(max_duration_s * 1e9))
        self.max_size_bytes = int(max_size_bytes)
        self.compression = compression
        self.chunk_interval_s = float(chunk_interval_s)
        self.chunk_size_bytes = int(chunk_size_bytes)
        self.custom_data = dict(custom_data or {})
        self._topics: dict[str, TopicSpec] = {}
        self._done: list[FileStats] = []
        self._current: StorageFile | None = None
        self._closed = False
        self._failure: BagWriteError | None = None
        self._listed: set[str] = set()  # files in the metadata.yaml on disk
        self._last_flush = time.monotonic()
        self._lock = threading.RLock()

    # ------------------------------------------------------------------ lifecycle
    def open(self) -> BagWriter:
        """Create the bag directory and its first file."""
        with self._lock:
            if self._current is not None or self._closed:
                raise UserError(f"bag {self.path} was already opened")
            if self.path.exists() or self.path.is_symlink():
                raise UserError(
                    f"{self.path} exists already; refusing to overwrite a bag "
                    "(choose another output directory)"
                )
            try:
                self.path.mkdir(parents=True)
            except OSError as exc:
                raise UserError(f"cannot create bag directory {self.path}: {exc}") from None
            try:
                self._current = self._new_file(0)
                self._write_metadata()
            except OSError as exc:
                raise self._fail(exc, "starting the bag") from None
        return self

    def close(self) -> WriteSummary:
        """Finish the current file and write the final metadata.yaml. Idempotent.

        After a :class:`BagWriteError` it only returns what was completed.
        """
        with self._lock:
            if not self._closed and self._current is not None:
                current, self._current = self._current, None
                self._closed = True
                try:
                    self._done.append(current.close(self.custom_data))
                    self._write_metadata()
                except OSError as exc:
                    current.abort()
                    raise self._fail(exc, f"closing {current.path.name}") from None
            self._closed = True
            return self._summary()

    def __enter__(self) -> BagWriter:
        return self.open()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    # ------------------------------------------------------------------ topics and messages
    def add_topic(
        self,
        topic: str,
        msgtype: str,
        offered_qos_profiles: str | Sequence[Qos] | None = None,
        type_description_hash: str | None = None,
    ) -> TopicSpec:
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
                    raise UserError(
                        f"topic {topic} is already recorded as {have.msgtype}, "
                        f"cannot add it again as {msgtype}"
                    )
                return have
            msgdef, rihs01 = message_definition(msgtype)
            spec = TopicSpec(topic, msgtype, msgdef, type_description_hash or rihs01, qos)
            assert self._current is not None
            try:
                self._current.add(spec)
                self._topics[topic] = spec
                self._write_metadata()
            except OSError as exc:
                raise self._fail(exc, f"adding topic {topic}") from None
            return spec

    def write(self, topic: str, stamp_ns: int, data: bytes | bytearray | memoryview) -> None:
        """Append one serialized (CDR) message of a declared topic, logged at ``stamp_ns``."""
        with self._lock:
            self._require_open()
            if topic not in self._topics:
                raise UserError(f"topic {topic} was not added to bag {self.path}")
            current = self._current
            assert current is not None
            try:
                if current.stats.message_count and self._split_due(current, stamp_ns):
                    current = self._split()
                current.write(
                    topic, int(stamp_ns), bytes(data) if isinstance(data, bytearray) else data
                )
                self._flush_if_due(current)
            except OSError as exc:
                raise self._fail(exc, "writing a message") from None

    def flush(self) -> None:
        """Write the open chunk out now (see ``chunk_interval_s``)."""
        with self._lock:
            if self._current is not None and self._failure is None:
                try:
                    self._current.flush()
                except OSError as exc:
                    raise self._fail(exc, "flushing the open chunk") from None
                self._last_flush = time.monotonic()

    def split(self) -> None:
        """Close the current file now and continue in a new one (if it holds messages)."""
        with self._lock:
            self._require_open()
            assert self._current is not None
            if self._current.stats.message_count:
                try:
                    self._split()
                except OSError as exc:
                    raise self._fail(exc, "starting a new file") from None

    def flush_if_due(self) -> bool:
        """Write the open chunk out if ``chunk_interval_s`` has passed.

        For a caller's timer, so an idle writer loses at most that interval. True when a chunk was
        written.
        """
        with self._lock:
            if self._current is None or self._failure is not None:
                return False
            try:
                return self._flush_if_due(self._current)
            except OSError as exc:
                raise self._fail(exc, "flushing the open chunk") from None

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
        """Messages written so far, all topics."""
        return sum(self.topic_counts.values())

    @property
    def files(self) -> list[str]:
        """File names so far, the open one last."""
        return [f.path for f in self._done] + ([self._current.stats.path] if self._current else [])

    @property
    def failure(self) -> BagWriteError | None:
        """The error that ended the recording, if one did."""
        return self._failure

    # ------------------------------------------------------------------ internals
    def _require_open(self) -> None:
        if self._failure is not None:
            raise self._failure
        if self._closed:
            raise UserError(f"bag {self.path} is closed")
        if self._current is None:
            raise UserError(f"bag {self.path} is not open (call open() or use 'with')")

    def _flush_if_due(self, current: StorageFile) -> bool:
        if not (
            self.chunk_interval_s
            and current.pending_bytes
            and time.monotonic() - self._last_flush >= self.chunk_interval_s
        ):
            return False
        current.flush()
        self._last_flush = time.monotonic()
        return True

    def _new_file(self, index: int) -> StorageFile:
        file = StorageFile(
            self.path, f"{self.path.name}_{index}", self.compression, self.chunk_size_bytes
        )
        for spec in self._topics.values():
            file.add(spec)
        return file

    def _split_due(self, current: StorageFile, stamp_ns: int) -> bool:
        if self.max_duration_ns and stamp_ns - current.stats.start_ns >= self.max_duration_ns:
            return True
        return bool(self.max_size_bytes) and current.size_bytes() >= self.max_size_bytes

    def _split(self) -> StorageFile:
        assert self._current is not None
        self._done.append(self._current.close(self.custom_data))
        self._current = None
        self._write_metadata()  # lists the file just closed before the next one exists
        self._current = self._new_file(len(self._done))
        return self._current

    def _write_metadata(self) -> None:
        # Only closed files are listed: every listed file is then readable at any moment.
        write_metadata(
            self.path, build_metadata(self._done, list(self._topics.values()), self.custom_data)
        )
        self._listed = {f.path for f in self._done}

    def _fail(self, exc: OSError, during: str) -> BagWriteError:
        """Stop the bag after a file-system error; the message says what is left on disk."""
        if self._failure is not None:
            return self._failure
        if self._current is not None:
            self._current.abort()
            self._current = None
        self._closed = True
        done = [f.path for f in self._done]
        listed = ", ".join(n for n in done if n in self._listed) or "none"
        text = (
            f"cannot write bag {self.path} ({during}): {exc.strerror or exc}; recording "
            f"stopped. Complete files listed in metadata.yaml: {listed}."
        )
        unlisted = [n for n in done if n not in self._listed]
        if unlisted:
            text += f" Complete but not listed (metadata.yaml not updated): {', '.join(unlisted)}."
        incomplete = sorted(
            (p.name for p in self.path.glob("*.mcap") if p.name not in done),
            key=lambda n: (len(n), n),
        )
        if incomplete:
            text += f" Incomplete: {', '.join(incomplete)}."
        if incomplete or unlisted:
            text += (
                f" Once there is space, 'road-id bag recover {self.path}' restores "
                "every complete chunk."
            )
        self._failure = BagWriteError(text)
        return self._failure

    def _summary(self) -> WriteSummary:
        counts = self.topic_counts
        return WriteSummary(
            self.path, tuple(f.path for f in self._done), counts, sum(counts.values())
        )
