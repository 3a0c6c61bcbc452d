"""Read rosbag2 bags (MCAP or sqlite3, as rosbags reads them): messages, summary, decoding.

Messages come out as serialized CDR bytes with their log time (the recorder's
receive time, ns since epoch), file after file, in log-time order within a file.
:func:`deserialize` turns bytes into the live rclpy message class (the one
``msg_adapters`` converts), through ``rclpy.serialization``; rclpy is imported only
when it is called, and no ``rclpy.init`` is needed.
"""
from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rosbags.interfaces import Qos
from rosbags.rosbag2 import Reader
from rosbags.rosbag2.errors import ReaderError

from road_id.io.bags.metadata import METADATA_FILE, load_metadata
from road_id.io.bags.msgtypes import resolve_msg_class
from road_id.errors import UserError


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
    storage: str                       #: ``mcap`` or ``sqlite3``
    files: tuple[str, ...]
    topics: tuple[TopicInfo, ...]
    message_count: int
    start_ns: int                      #: first message's log time (ns); 0 when empty
    end_ns: int                        #: last message's log time (ns); 0 when empty
    chunk_compression: str             #: MCAP chunk compression seen ('' = none)
    ros_distro: str

    @property
    def duration_s(self) -> float:
        """Time from the first to the last message (s)."""
        return (self.end_ns - self.start_ns) / 1e9 if self.message_count else 0.0

    def topic(self, name: str) -> TopicInfo:
        """The topic called ``name``; UserError listing the bag's topics otherwise."""
        for t in self.topics:
            if t.name == name:
                return t
        raise UserError(f"topic {name!r} is not in bag {self.path}; it has: "
                        f"{', '.join(t.name for t in self.topics) or 'no topics'}")

    def format(self) -> str:
        """Human-readable summary, like ``ros2 bag info``."""
        lines = [f"Bag:          {self.path}",
                 f"Storage:      {self.storage} ({len(self.files)} file(s): {', '.join(self.files)})",
                 f"Compression:  {self.chunk_compression or 'none'}",
                 f"Duration:     {self.duration_s:.3f} s",
                 f"Start (ns):   {self.start_ns}",
                 f"Messages:     {self.message_count}",
                 "Topics:"]
        width = max((len(t.name) for t in self.topics), default=0)
        for t in self.topics:
            lines.append(f"  {t.name:<{width}}  {t.msgtype:<36} {t.message_count:>9} msgs")
        return "\n".join(lines)


def _open(bag_dir: str | Path) -> Reader:
    path = Path(bag_dir)
    if not path.is_dir():
        raise UserError(f"{path} is not a bag directory")
    if not (path / METADATA_FILE).is_file():
        hint = " (an unfinished recording? try 'road-id bag recover')" if any(
            path.glob("*.mcap")) else ""
        raise UserError(f"{path} is not a rosbag2 bag: no {METADATA_FILE}{hint}")
    reader = Reader(path)
    try:
        reader.open()
    except (ReaderError, KeyError, ValueError, OSError) as exc:
        raise UserError(f"cannot open bag {path}: {exc} (if a recording crashed, "
                        "'road-id bag recover' restores it)") from None
    return reader


def read_messages(bag_dir: str | Path, topics: Iterable[str] | None = None
                  ) -> Iterator[tuple[str, str, int, bytes]]:
    """Yield ``(topic, msgtype, stamp_ns, raw_cdr_bytes)`` for every message of the bag.

    ``topics`` restricts to those names; a name the bag does not hold is a UserError
    (so a typo never reads as "no data").
    """
    reader = _open(bag_dir)
    try:
        connections = list(reader.connections)
        if topics is not None:
            wanted = set(topics)
            missing = wanted - {c.topic for c in connections}
            if missing:
                raise UserError(f"bag {bag_dir} has no topic {', '.join(sorted(missing))}; it has: "
                                f"{', '.join(sorted({c.topic for c in connections}))}")
            connections = [c for c in connections if c.topic in wanted]
            if not connections:
                return
        try:
            for conn, stamp, raw in reader.messages(connections=connections):
                yield conn.topic, conn.msgtype, stamp, raw
        except ReaderError as exc:
            raise UserError(f"bag {bag_dir} is damaged: {exc} (try 'road-id bag recover')") from None
    finally:
        reader.close()


def deserialize(raw: bytes, msgtype: str) -> Any:
    """Decode CDR bytes into an instance of the rclpy message class of ``msgtype``."""
    from rclpy.serialization import deserialize_message

    return deserialize_message(raw, resolve_msg_class(msgtype))


def bag_info(bag_dir: str | Path) -> BagInfo:
    """Topics, types, counts, time span and files of a bag."""
    path = Path(bag_dir)
    reader = _open(path)
    try:
        meta = load_metadata(path)
        files = tuple(Path(str(p)).name for p in meta.get("relative_file_paths") or [])
        storage_id = str(meta.get("storage_identifier", ""))
        topics = []
        for name, info in sorted(reader.topics.items()):
            conn = info.connections[0]
            topics.append(TopicInfo(name, info.msgtype or conn.msgtype, info.msgcount,
                                    tuple(getattr(conn.ext, "offered_qos_profiles", ())),
                                    conn.digest))
        count = reader.message_count
        start = reader.start_time if count else 0
        end = reader.end_time - 1 if count else 0  # rosbags reports end as last + 1 ns
        distro = reader.ros_distro or ""
    finally:
        reader.close()
    return BagInfo(path, storage_id, files, tuple(topics), count, start, end,
                   _chunk_compression(path, files), distro)


def _chunk_compression(bag_dir: Path, files: tuple[str, ...]) -> str:
    from mcap.reader import make_reader

    found: set[str] = set()
    for name in files:
        if not name.endswith(".mcap"):
            continue
        try:
            with (bag_dir / name).open("rb") as fh:
                summary = make_reader(fh).get_summary()
        except Exception:  # noqa: BLE001 - informational only; the Reader opened the file
            continue
        if summary is not None:
            found.update(c.compression for c in summary.chunk_indexes)
    found.discard("")
    return ",".join(sorted(found))
