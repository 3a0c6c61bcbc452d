"""Read rosbag2 bags: messages, summary, decoding; damage and unfinished recordings reported.

MCAP bags are read file by file with :mod:`road_id.io.bags.chunks` (every chunk's CRC
checked; a damaged chunk is skipped with a warning naming it, through ``on_damage``,
by default the ``road_id.io.bags`` logger). sqlite3 bags are read by ``rosbags``.

Messages come out as serialized CDR bytes with their log time (the recorder's
receive time, ns since epoch), file after file, in log-time order within a file.
:func:`deserialize` turns bytes into the live rclpy message class (the one
``msg_adapters`` converts), through ``rclpy.serialization``; rclpy is imported only
when it is called, and no ``rclpy.init`` is needed.

A bag whose recording did not end with ``close()`` (an MCAP file without footer, or a
file that metadata.yaml does not list) is refused with a UserError that says how many
messages ``road-id bag recover`` can restore: reading only its closed files would pass
for the whole recording.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rosbags.interfaces import Qos

from road_id.errors import UserError
from road_id.io.bags.chunks import ChunkDamage, McapFile, iter_messages
from road_id.io.bags.layout import BagLayout, open_layout
from road_id.io.bags.msgtypes import resolve_msg_class
from road_id.io.bags.qos import parse_offered_qos

LOG = logging.getLogger("road_id.io.bags")
_reported: set[tuple[str, str, int]] = set()


def log_damage(damage: ChunkDamage, bag_dir: Path | None = None) -> None:
    """Warn once per damaged chunk and process (the default ``on_damage``)."""
    key = (str(bag_dir or ""), damage.file, damage.offset)
    if key not in _reported:
        _reported.add(key)
        where = f"bag {bag_dir}: " if bag_dir else ""
        LOG.warning(
            "warning: %s%s (road-id bag recover rewrites the bag without it)",
            where,
            damage.describe(),
        )


@dataclass(frozen=True)
class TopicInfo:
    """One topic of a bag."""

    name: str
    msgtype: str
    message_count: int
    offered_qos_profiles: tuple[Qos, ...]
    type_description_hash: str


@dataclass(frozen=True)
class BagInfo:
    """Summary of a bag (from metadata.yaml and the storage files' summaries)."""

    path: Path
    storage: str  #: ``mcap`` or ``sqlite3``
    files: tuple[str, ...]
    topics: tuple[TopicInfo, ...]
    message_count: int
    start_ns: int  #: first message's log time (ns); 0 when empty
    end_ns: int  #: last message's log time (ns); 0 when empty
    chunk_compression: str  #: MCAP chunk compression seen ('' = none)
    ros_distro: str
    chunks: int = 0  #: MCAP chunks in the files' indexes
    verified: bool = False  #: every chunk was read and checked
    unchecked_chunks: int = 0  #: chunks without CRC (when verified)
    damage: tuple[ChunkDamage, ...] = ()  #: damaged chunks found (when verified)

    @property
    def duration_s(self) -> float:
        """Time from the first to the last message (s)."""
        return (self.end_ns - self.start_ns) / 1e9 if self.message_count else 0.0

    def topic(self, name: str) -> TopicInfo:
        """Return the topic called ``name``; UserError listing the bag's topics otherwise."""
        for t in self.topics:
            if t.name == name:
                return t
        raise UserError(
            f"topic {name!r} is not in bag {self.path}; it has: "
            f"{', '.join(t.name for t in self.topics) or 'no topics'}"
        )

    def format(self) -> str:
        """Human-readable summary, like ``ros2 bag info``, with the chunk check."""
        lines = [
            f"Bag:          {self.path}",
            f"Storage:      {self.storage} ({len(self.files)} file(s): {', '.join(self.files)})",
            f"Compression:  {self.chunk_compression or 'none'}",
            f"Duration:     {self.duration_s:.3f} s",
            f"Start (ns):   {self.start_ns}",
            f"Messages:     {self.message_count}",
        ]
        if self.storage == "mcap":
            lines.append(f"Chunks:       {self.chunks}" + (self._check() if self.verified else ""))
        lines.append("Topics:")
        width = max((len(t.name) for t in self.topics), default=0)
        for t in self.topics:
            lines.append(f"  {t.name:<{width}}  {t.msgtype:<36} {t.message_count:>9} msgs")
        lines.extend(f"  DAMAGED: {d.describe()}" for d in self.damage)
        if self.damage:
            lines.append(
                f"  the messages of {len(self.damage)} damaged chunk(s) are unreadable; "
                f"'road-id bag recover {self.path}' rewrites the bag without them"
            )
        return "\n".join(lines)

    def _check(self) -> str:
        if self.damage:
            return f", {len(self.damage)} DAMAGED (listed below)"
        if self.unchecked_chunks == self.chunks and self.chunks:
            return ", written without CRCs: damage cannot be detected"
        if self.unchecked_chunks:
            return f", CRCs good ({self.unchecked_chunks} written without CRC, not checkable)"
        return ", every CRC good"


def _topic_filter(layout: BagLayout, topics: Iterable[str] | None) -> set[str] | None:
    if topics is None:
        return None
    wanted = set(topics)
    have = set(layout.topic_types)
    missing = wanted - have
    if missing:
        raise UserError(
            f"bag {layout.path} has no topic {', '.join(sorted(missing))}; "
            f"it has: {', '.join(sorted(have)) or 'no topics'}"
        )
    return wanted


def read_messages(
    bag_dir: str | Path,
    topics: Iterable[str] | None = None,
    on_damage: Callable[[ChunkDamage], None] | None = None,
) -> Iterator[tuple[str, str, int, bytes]]:
    """Yield ``(topic, msgtype, stamp_ns, raw_cdr_bytes)`` for every message of the bag.

    ``topics`` restricts to those names; a name the bag does not hold is a UserError
    (so a typo never reads as "no data"). A damaged chunk is skipped and passed to
    ``on_damage`` (default: :func:`log_damage`). An unfinished recording is a UserError.
    """
    layout = open_layout(bag_dir)
    wanted = _topic_filter(layout, topics)
    if layout.storage == "sqlite3":
        yield from _rosbags_messages(layout, wanted)
        return
    report = on_damage or (lambda d: log_damage(d, layout.path))
    for path in layout.files:
        with McapFile(path) as mfile:
            if mfile.status == "summary damaged":
                report(ChunkDamage(path.name, 0, 0, mfile.problem, kind="summary"))
            for channel, schema, message in iter_messages(mfile, report, wanted):
                yield (
                    channel.topic,
                    schema.name if schema else layout.topic_types.get(channel.topic, ""),
                    message.log_time,
                    message.data,
                )


def _rosbags_messages(
    layout: BagLayout, wanted: set[str] | None
) -> Iterator[tuple[str, str, int, bytes]]:
    from rosbags.rosbag2 import Reader
    from rosbags.rosbag2.errors import ReaderError

    try:
        with Reader(layout.path) as reader:
            conns = [c for c in reader.connections if wanted is None or c.topic in wanted]
            if not conns:
                return
            for conn, stamp, raw in reader.messages(connections=conns):
                yield conn.topic, conn.msgtype, stamp, raw
    except (ReaderError, OSError, KeyError, ValueError, TypeError) as exc:
        raise UserError(f"cannot read bag {layout.path}: {exc}") from None


def deserialize(raw: bytes, msgtype: str) -> Any:
    """Decode CDR bytes into an instance of the rclpy message class of ``msgtype``."""
    from rclpy.serialization import deserialize_message

    return deserialize_message(raw, resolve_msg_class(msgtype))


def bag_info(
    bag_dir: str | Path,
    *,
    verify: bool = False,
    on_damage: Callable[[ChunkDamage], None] | None = None,
) -> BagInfo:
    """Topics, types, counts, time span and files of a bag.

    With ``verify`` every chunk is read and checked (``damage`` lists what fails);
    otherwise only the files' summaries are read. An unfinished recording is a UserError.
    """
    layout = open_layout(bag_dir)
    if layout.storage == "sqlite3":
        return _rosbags_info(layout)
    counts: dict[str, int] = {t: 0 for t in layout.topic_types}
    types = dict(layout.topic_types)
    qos: dict[str, tuple[Qos, ...]] = {}
    hashes = {t: h for t, h in layout.topic_hashes.items() if h}
    total, start, end, chunks, unchecked = 0, 0, 0, 0, 0
    compression: set[str] = set()
    damage: list[ChunkDamage] = []

    def note(d: ChunkDamage) -> None:
        damage.append(d)
        if on_damage:
            on_damage(d)

    for path in layout.files:
        with McapFile(path) as mfile:
            summary = mfile.summary
            if summary is None:  # footer present, summary damaged: count by reading
                note(ChunkDamage(path.name, 0, 0, mfile.problem, kind="summary"))
                for channel, schema, message in iter_messages(mfile, note):
                    types.setdefault(channel.topic, schema.name if schema else "")
                    counts[channel.topic] = counts.get(channel.topic, 0) + 1
                    start = min(start or message.log_time, message.log_time)
                    end = max(end, message.log_time)
                    total += 1
                continue
            for channel in summary.channels.values():
                schema = summary.schemas.get(channel.schema_id)
                types.setdefault(channel.topic, schema.name if schema else "")
                counts.setdefault(channel.topic, 0)
                if channel.topic not in qos and channel.metadata.get("offered_qos_profiles"):
                    try:
                        qos[channel.topic] = tuple(
                            parse_offered_qos(channel.metadata["offered_qos_profiles"])
                        )
                    except UserError:
                        pass
                if channel.metadata.get("topic_type_hash"):
                    hashes.setdefault(channel.topic, channel.metadata["topic_type_hash"])
            stats = summary.statistics
            if stats is not None and stats.message_count:
                for cid, n in stats.channel_message_counts.items():
                    if cid in summary.channels:
                        counts[summary.channels[cid].topic] += n
                start = min(start or stats.message_start_time, stats.message_start_time)
                end = max(end, stats.message_end_time)
                total += stats.message_count
            chunks += len(summary.chunk_indexes)
            compression.update(c.compression for c in summary.chunk_indexes)
            if verify:
                for block in mfile.blocks():
                    if block.damage is not None:
                        note(block.damage)
                unchecked += mfile.unchecked_chunks
    for name, q in layout.topic_qos.items():
        qos.setdefault(name, q)
    topics = tuple(
        TopicInfo(name, types[name], counts.get(name, 0), qos.get(name, ()), hashes.get(name, ""))
        for name in sorted(types)
    )
    compression.discard("")
    return BagInfo(
        layout.path,
        "mcap",
        tuple(p.name for p in layout.files),
        topics,
        total,
        start if total else 0,
        end if total else 0,
        ",".join(sorted(compression)),
        layout.ros_distro,
        chunks,
        verify,
        unchecked,
        tuple(damage),
    )


def _rosbags_info(layout: BagLayout) -> BagInfo:
    from rosbags.rosbag2 import Reader
    from rosbags.rosbag2.errors import ReaderError

    try:
        with Reader(layout.path) as reader:
            topics = []
            for name, info in sorted(reader.topics.items()):
                conn = info.connections[0]
                topics.append(
                    TopicInfo(
                        name,
                        info.msgtype or conn.msgtype,
                        info.msgcount,
                        tuple(getattr(conn.ext, "offered_qos_profiles", ())),
                        conn.digest,
                    )
                )
            count = reader.message_count
            start = reader.start_time if count else 0
            end = reader.end_time - 1 if count else 0  # rosbags reports end as last + 1 ns
    except (ReaderError, OSError, KeyError, ValueError, TypeError) as exc:
        raise UserError(f"cannot read bag {layout.path}: {exc}") from None
    return BagInfo(
        layout.path,
        "sqlite3",
        tuple(p.name for p in layout.files),
        tuple(topics),
        count,
        start,
        end,
        "",
        layout.ros_distro,
    )
