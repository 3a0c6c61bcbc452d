"""Restore a rosbag2 MCAP bag left unfinished by a crash.

A recording killed before ``close()`` leaves its last MCAP file without summary and
footer, and ``metadata.yaml`` missing or stale (listing only the files closed before
the crash). :func:`recover_bag`:

1. keeps every intact file (one whose footer and summary read back) as it is;
2. reads every other file from the start with ``mcap``'s stream reader, takes each
   complete record (schemas, channels, and the messages of each complete chunk) and
   stops at the first incomplete one (the truncated tail);
3. rewrites those messages, unchanged and in file order, into a valid MCAP file of the
   same name through rosbags' Writer, chunks zstd-compressed when the original's were
   compressed (zstd or lz4), else uncompressed (the damaged original is kept as
   ``<file>.mcap.orig`` unless ``keep_backup=False``);
4. writes a fresh metadata.yaml for all files and checks it reads back with rosbags.

What cannot be recovered is reported, never dropped silently: the bytes of the
truncated tail and which record they began (an incomplete chunk loses its messages;
an incomplete message index or summary loses none), chunks that do not decode, and
messages whose channel record was lost.
"""
from __future__ import annotations

import struct
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, Footer, Message, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from rosbags.rosbag2 import Reader
from rosbags.rosbag2.errors import ReaderError

from road_id.io.bags.metadata import (
    METADATA_FILE,
    FileStats,
    TopicSpec,
    build_metadata,
    load_metadata,
    split_index,
    topics_from_metadata,
    write_metadata,
)
from road_id.io.bags.msgtypes import message_definition, register_definition
from road_id.io.bags.qos import parse_offered_qos
from road_id.io.bags.writer import StorageFile
from road_id.errors import UserError

BACKUP_SUFFIX = ".orig"
_LOSES_MESSAGES = {Opcode.CHUNK, Opcode.MESSAGE}


@dataclass
class FileReport:
    """What recovery found in one storage file."""

    name: str
    status: str                    #: 'intact', 'recovered' or 'empty' (nothing recoverable)
    topic_counts: dict[str, int] = field(default_factory=dict)
    lost_bytes: int = 0            #: bytes after the last complete record
    lost_record: str = ""          #: kind of the record the lost tail began, '' if none
    lost_messages_unknown: bool = False  #: the tail began a chunk/message: its count is unknown
    bad_chunks: int = 0            #: complete chunks that failed to decode
    orphan_messages: int = 0       #: messages whose channel record was never found
    backup: Path | None = None

    @property
    def message_count(self) -> int:
        return sum(self.topic_counts.values())


@dataclass
class RecoveryReport:
    """Outcome of :func:`recover_bag`."""

    bag_dir: Path
    files: list[FileReport]
    recovered: dict[str, int]      #: messages per topic now in the bag
    previous: dict[str, int]       #: per topic in the old metadata.yaml (closed files only)
    metadata_before: str           #: 'missing', 'unreadable' or 'present'
    notes: list[str] = field(default_factory=list)

    @property
    def message_count(self) -> int:
        return sum(self.recovered.values())

    @property
    def lost_bytes(self) -> int:
        return sum(f.lost_bytes for f in self.files)

    @property
    def messages_lost_unknown(self) -> bool:
        """True when a truncated chunk (of unknown message count) could not be recovered."""
        return any(f.lost_messages_unknown or f.bad_chunks for f in self.files)

    @property
    def changed(self) -> bool:
        return any(f.status != "intact" for f in self.files) or self.metadata_before != "present"

    def format(self) -> str:
        """Human-readable report: per file, per topic, and what was lost."""
        lines = [f"Recovered bag {self.bag_dir} (metadata.yaml was {self.metadata_before})"]
        for f in self.files:
            line = f"  {f.name}: {f.status}, {f.message_count} messages"
            if f.lost_bytes:
                line += f"; lost tail of {f.lost_bytes} bytes starting {f.lost_record or 'a record'}"
                line += (" (its messages are lost)" if f.lost_messages_unknown
                         else " (no messages in it)")
            if f.bad_chunks:
                line += f"; {f.bad_chunks} undecodable chunk(s) skipped"
            if f.orphan_messages:
                line += f"; {f.orphan_messages} messages without channel dropped"
            if f.backup:
                line += f"; original kept as {f.backup.name}"
            lines.append(line)
        lines.append("  messages per topic (recovered / in old metadata.yaml):")
        for topic in sorted(set(self.recovered) | set(self.previous)):
            prev = self.previous.get(topic)
            lines.append(f"    {topic}: {self.recovered.get(topic, 0)}"
                         f" / {prev if prev is not None else '-'}")
        lines.append(f"  total: {self.message_count} messages; lost tail bytes: {self.lost_bytes}")
        lines.extend(f"  note: {n}" for n in self.notes)
        return "\n".join(lines)


def is_bag_dir(path: Path) -> bool:
    """A directory holding metadata.yaml or .mcap files."""
    return path.is_dir() and ((path / METADATA_FILE).is_file() or any(path.glob("*.mcap")))


def recover_bag(bag_dir: str | Path, *, keep_backup: bool = True) -> RecoveryReport:
    """Restore the bag at ``bag_dir`` in place; see the module docstring.

    Raises UserError when ``bag_dir`` is not a bag directory or not an MCAP bag.
    """
    path = Path(bag_dir)
    if not path.is_dir():
        raise UserError(f"{path} is not a directory")
    if not is_bag_dir(path):
        raise UserError(f"{path} is not a rosbag2 bag directory: no {METADATA_FILE} and no "
                        ".mcap files")
    old_info: dict[str, Any] = {}
    metadata_before = "missing"
    if (path / METADATA_FILE).is_file():
        try:
            old_info = load_metadata(path)
            metadata_before = "present"
        except UserError:
            metadata_before = "unreadable"
    if old_info and str(old_info.get("storage_identifier", "mcap")) != "mcap":
        raise UserError(f"{path} uses storage {old_info.get('storage_identifier')!r}; only mcap "
                        "bags can be recovered")
    old_topics = topics_from_metadata(old_info) if old_info else {}
    notes: list[str] = []
    _remove_writer_leftovers(path)

    files = sorted(path.glob("*.mcap"), key=lambda p: (split_index(p), p.name))
    listed = {Path(str(p)).name for p in old_info.get("relative_file_paths") or []}
    missing = sorted(listed - {p.name for p in files})
    if missing:
        notes.append(f"files listed in the old metadata.yaml but absent: {', '.join(missing)}")

    reports: list[FileReport] = []
    stats: list[FileStats] = []
    specs: dict[str, TopicSpec] = {}
    for file in files:
        intact = _read_intact(file)
        if intact is not None:
            file_stats, file_specs = intact
            report = FileReport(file.name, "intact", dict(file_stats.topic_counts))
        else:
            report, file_stats, file_specs = _rewrite(path, file, old_topics, keep_backup)
        reports.append(report)
        for spec in file_specs:
            have = specs.setdefault(spec.name, spec)
            if have.msgtype != spec.msgtype:
                notes.append(f"{file.name}: topic {spec.name} has type {spec.msgtype}, "
                             f"earlier files {have.msgtype}; kept {have.msgtype} in metadata")
        if file_stats is not None:
            stats.append(file_stats)

    custom = old_info.get("custom_data") if isinstance(old_info.get("custom_data"), dict) else None
    write_metadata(path, build_metadata(stats, list(specs.values()),
                                        {str(k): str(v) for k, v in (custom or {}).items()}))
    recovered = _verify(path, stats)
    previous = {name: t["count"] for name, t in old_topics.items()}
    return RecoveryReport(path, reports, recovered, previous, metadata_before, notes)


# --------------------------------------------------------------------------- internals
def _remove_writer_leftovers(bag_dir: Path) -> None:
    """Temporary files BagWriter may leave when killed between two steps."""
    for tmp in [*bag_dir.glob(".*.metadata.yaml"), *bag_dir.glob(".*.metadata.yaml.tmp"),
                bag_dir / (METADATA_FILE + ".tmp")]:
        tmp.unlink(missing_ok=True)
    for sub in bag_dir.iterdir():
        if sub.is_dir() and split_index(sub.name + ".mcap") >= 0 and not any(sub.iterdir()):
            sub.rmdir()


def _spec(channel: Channel, schema: Schema | None, old_topics: dict[str, dict[str, Any]]
          ) -> TopicSpec:
    if schema is None:
        raise UserError(f"channel {channel.topic} has no schema record")
    msgtype = schema.name
    msgdef = schema.data.decode("utf-8", errors="replace")
    qos = tuple(parse_offered_qos(channel.metadata.get("offered_qos_profiles", "")))
    old = old_topics.get(channel.topic)
    if old and old["type"] == msgtype and old["type_description_hash"]:
        rihs01 = old["type_description_hash"]
    else:
        try:
            rihs01 = message_definition(msgtype)[1]
        except UserError:
            rihs01 = register_definition(msgtype, msgdef)
    return TopicSpec(channel.topic, msgtype, msgdef, rihs01, qos, channel.message_encoding)


def _read_intact(file: Path) -> tuple[FileStats, list[TopicSpec]] | None:
    """Figures of a file with a readable summary, or None when it needs recovery."""
    try:
        with file.open("rb") as fh:
            reader = make_reader(fh)
            reader.get_header()
            summary = reader.get_summary()
            if summary is None:
                return None
            stats = FileStats(file.name)
            by_id = summary.channels
            if summary.statistics is not None:
                st = summary.statistics
                for cid, n in st.channel_message_counts.items():
                    if cid in by_id and n:
                        stats.topic_counts[by_id[cid].topic] = (
                            stats.topic_counts.get(by_id[cid].topic, 0) + n)
                stats.message_count = st.message_count
                if st.message_count:
                    stats.start_ns, stats.end_ns = st.message_start_time, st.message_end_time
            else:
                for _, channel, message in reader.iter_messages(log_time_order=False):
                    stats.add(channel.topic, message.log_time)
            specs = [_spec(ch, summary.schemas.get(ch.schema_id), {}) for ch in by_id.values()]
    except UserError:
        raise
    except Exception:  # noqa: BLE001 - any failure to read the summary means "damaged"
        return None
    return stats, specs


def _stream(fh: Any) -> Iterator[tuple[Any, int]]:
    """Complete records of a possibly truncated file, each with the offset after it."""
    for record in StreamReader(fh, emit_chunks=True).records:
        yield record, fh.tell()


def _rewrite(bag_dir: Path, file: Path, old_topics: dict[str, dict[str, Any]],
             keep_backup: bool) -> tuple[FileReport, FileStats | None, list[TopicSpec]]:
    backup = file.with_name(file.name + BACKUP_SUFFIX)
    if backup.exists():
        raise UserError(f"{backup} exists (an earlier recovery?); move it away and retry")
    file.replace(backup)
    report = FileReport(file.name, "recovered", backup=backup)
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    specs: dict[int, TopicSpec] = {}
    out: StorageFile | None = None
    size = backup.stat().st_size
    end = 0
    try:
        with backup.open("rb") as fh:
            def sink(records: list[Any]) -> None:
                nonlocal out
                for rec in records:
                    if isinstance(rec, Schema):
                        schemas[rec.id] = rec
                    elif isinstance(rec, Channel):
                        channels[rec.id] = rec
                    elif isinstance(rec, Message):
                        channel = channels.get(rec.channel_id)
                        if channel is None:
                            report.orphan_messages += 1
                            continue
                        if rec.channel_id not in specs:
                            specs[rec.channel_id] = _spec(channel, schemas.get(channel.schema_id),
                                                          old_topics)
                        if out is None:
                            out = StorageFile(bag_dir, file.stem, compression)
                        out.add(specs[rec.channel_id])
                        out.write(channel.topic, rec.log_time, rec.data)

            compression = "none"
            try:
                for record, offset in _stream(fh):
                    if isinstance(record, Chunk):
                        if record.compression and out is None:
                            compression = "zstd"
                        try:
                            inner = breakup_chunk(record)
                        except Exception:  # noqa: BLE001 - a corrupt chunk: skip, count it
                            report.bad_chunks += 1
                        else:
                            sink(inner)
                    else:
                        sink([record])
                    end = offset
                    if isinstance(record, Footer):
                        break
            except (McapError, EOFError, struct.error, ValueError, OSError, UnicodeDecodeError):
                pass  # the truncated tail: everything before ``end`` was taken
            if end < size:
                report.lost_bytes = size - end
                fh.seek(end)
                opcode = fh.read(1)
                kind = _record_name(opcode[0]) if opcode else "a partial record"
                report.lost_record = kind
                report.lost_messages_unknown = bool(opcode) and opcode[0] in _LOSES_MESSAGES
        stats = out.close() if out is not None else None
    except BaseException:
        if out is not None:
            out.abort()
            out.path.unlink(missing_ok=True)
        backup.replace(file)
        raise
    if stats is None:
        report.status = "empty"
    report.topic_counts = dict(stats.topic_counts) if stats else {}
    if not keep_backup:
        backup.unlink()
        report.backup = None
    return report, stats, list(specs.values())


def _record_name(opcode: int) -> str:
    try:
        return "a " + Opcode(opcode).name.lower().replace("_", " ") + " record"
    except ValueError:
        return f"an unknown record (opcode 0x{opcode:02x})"


def _verify(bag_dir: Path, stats: list[FileStats]) -> dict[str, int]:
    """Read the restored bag back with rosbags and check its counts per topic."""
    expected: dict[str, int] = {}
    for s in stats:
        for topic, n in s.topic_counts.items():
            expected[topic] = expected.get(topic, 0) + n
    counts: dict[str, int] = {}
    try:
        with Reader(bag_dir) as reader:
            for conn, _, _ in reader.messages():
                counts[conn.topic] = counts.get(conn.topic, 0) + 1
    except (ReaderError, OSError) as exc:
        raise UserError(f"the recovered bag {bag_dir} does not read back: {exc}") from None
    counts = {t: counts.get(t, 0) for t in set(counts) | set(expected)}
    if counts != {t: expected.get(t, 0) for t in counts}:
        raise UserError(f"the recovered bag {bag_dir} reads back {counts}, expected {expected}")
    return counts
