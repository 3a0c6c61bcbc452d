"""Restore a rosbag2 MCAP bag left unfinished by a crash, or holding damaged chunks.

A recording killed before ``close()`` leaves its last MCAP file without summary and
footer, and ``metadata.yaml`` missing or stale (listing only the files closed before
the crash); a damaged disk or copy leaves chunks that fail their CRC. :func:`recover_bag`:

1. keeps every intact file (footer and summary read back, every chunk passes its check)
   as it is;
2. reads every other file with :class:`road_id.io.bags.chunks.McapFile` (through its chunk
   index when the summary is good, else record by record, resynchronising after a damaged
   record on the next good chunk) and takes every good chunk's schemas, channels and
   messages, before and after any damaged one, up to the incomplete tail;
3. rewrites those messages, unchanged and in order, into a valid MCAP file of the same
   name (:class:`road_id.io.bags.storage.StorageFile`), chunks zstd-compressed when the
   original's were compressed, else uncompressed (the damaged original is kept as
   ``<file>.mcap.orig`` unless ``keep_backup=False``);
4. writes a fresh metadata.yaml for all files and checks that the bag reads back.

What cannot be recovered is reported, never dropped silently: the bytes of the
truncated tail and which record they began (an incomplete chunk loses its messages;
an incomplete message index or summary loses none), each damaged chunk (offset, time
range, reason), and messages whose channel record was lost.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mcap.opcode import Opcode
from mcap.records import Channel, Message, Schema

from road_id.errors import UserError
from road_id.io.bags.chunks import ChunkDamage, McapFile, record_name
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
from road_id.io.bags.storage import StorageFile

BACKUP_SUFFIX = ".orig"
_LOSES_MESSAGES = {Opcode.CHUNK, Opcode.MESSAGE}


@dataclass
class FileReport:
    """What recovery found in one storage file."""

    name: str
    status: str  #: 'intact', 'recovered' or 'empty' (nothing recoverable)
    topic_counts: dict[str, int] = field(default_factory=dict)
    lost_bytes: int = 0  #: bytes after the last complete record
    lost_record: str = ""  #: kind of the record the lost tail began, '' if none
    lost_messages_unknown: bool = False  #: the tail began a chunk/message: its count is unknown
    damage: list[ChunkDamage] = field(default_factory=list)  #: damaged chunks skipped
    orphan_messages: int = 0  #: messages whose channel record was never found
    backup: Path | None = None

    @property
    def message_count(self) -> int:
        """Messages recovered from this file, all topics."""
        return sum(self.topic_counts.values())

    @property
    def bad_chunks(self) -> int:
        """Damaged chunks skipped (their messages are lost)."""
        return sum(d.kind == "chunk" for d in self.damage)


@dataclass
class RecoveryReport:
    """Outcome of :func:`recover_bag`."""

    bag_dir: Path
    files: list[FileReport]
    recovered: dict[str, int]  #: messages per topic now in the bag
    previous: dict[str, int]  #: per topic in the old metadata.yaml (closed files only)
    metadata_before: str  #: 'missing', 'unreadable' or 'present'
    notes: list[str] = field(default_factory=list)

    @property
    def message_count(self) -> int:
        """Messages now in the bag, all topics."""
        return sum(self.recovered.values())

    @property
    def lost_bytes(self) -> int:
        """Bytes lost after the last complete record, summed over the files."""
        return sum(f.lost_bytes for f in self.files)

    @property
    def messages_lost_unknown(self) -> bool:
        """True when a truncated chunk (of unknown message count) could not be recovered."""
        return any(f.lost_messages_unknown or f.bad_chunks for f in self.files)

    @property
    def changed(self) -> bool:
        """True when a file was recovered or metadata.yaml was missing or unreadable."""
        return any(f.status != "intact" for f in self.files) or self.metadata_before != "present"

    def format(self) -> str:
        """Human-readable report: per file, per topic, and what was lost."""
        lines = [f"Recovered bag {self.bag_dir} (metadata.yaml was {self.metadata_before})"]
        for f in self.files:
            line = f"  {f.name}: {f.status}, {f.message_count} messages"
            if f.lost_bytes:
                line += (
                    f"; lost tail of {f.lost_bytes} bytes starting {f.lost_record or 'a record'}"
                )
                line += (
                    " (its messages are lost)"
                    if f.lost_messages_unknown
                    else " (no messages in it)"
                )
            if f.bad_chunks:
                line += f"; {f.bad_chunks} damaged chunk(s) skipped (their messages are lost)"
            if f.orphan_messages:
                line += f"; {f.orphan_messages} messages without channel dropped"
            if f.backup:
                line += f"; original kept as {f.backup.name}"
            lines.append(line)
            lines.extend(f"    {d.describe()}" for d in f.damage)
        lines.append("  messages per topic (recovered / in old metadata.yaml):")
        for topic in sorted(set(self.recovered) | set(self.previous)):
            prev = self.previous.get(topic)
            lines.append(
                f"    {topic}: {self.recovered.get(topic, 0)}"
                f" / {prev if prev is not None else '-'}"
            )
        lines.append(f"  total: {self.message_count} messages; lost tail bytes: {self.lost_bytes}")
        lines.extend(f"  note: {n}" for n in self.notes)
        return "\n".join(lines)


def is_bag_dir(path: Path) -> bool:
    """Tell whether ``path`` is a directory holding metadata.yaml or .mcap files."""
    return path.is_dir() and ((path / METADATA_FILE).is_file() or any(path.glob("*.mcap")))


def recover_bag(bag_dir: str | Path, *, keep_backup: bool = True) -> RecoveryReport:
    """Restore the bag at ``bag_dir`` in place; see the module docstring.

    Raises UserError when ``bag_dir`` is not a bag directory or not an MCAP bag.
    """
    path = Path(bag_dir)
    if not path.is_dir():
        raise UserError(f"{path} is not a directory")
    if not is_bag_dir(path):
        raise UserError(
            f"{path} is not a rosbag2 bag directory: no {METADATA_FILE} and no .mcap files"
        )
    old_info: dict[str, Any] = {}
    metadata_before = "missing"
    if (path / METADATA_FILE).is_file():
        try:
            old_info = _usable(load_metadata(path))
            metadata_before = "present"
        except UserError:
            metadata_before = "unreadable"
    if old_info and str(old_info.get("storage_identifier", "mcap")) != "mcap":
        raise UserError(
            f"{path} uses storage {old_info.get('storage_identifier')!r}; only mcap "
            "bags can be recovered"
        )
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
                notes.append(
                    f"{file.name}: topic {spec.name} has type {spec.msgtype}, "
                    f"earlier files {have.msgtype}; kept {have.msgtype} in metadata"
                )
        if file_stats is not None:
            stats.append(file_stats)

    custom = old_info.get("custom_data") if isinstance(old_info.get("custom_data"), dict) else None
    write_metadata(
        path,
        build_metadata(
            stats, list(specs.values()), {str(k): str(v) for k, v in (custom or {}).items()}
        ),
    )
    recovered = _verify(path, stats)
    previous = {name: t["count"] for name, t in old_topics.items()}
    return RecoveryReport(path, reports, recovered, previous, metadata_before, notes)


# --------------------------------------------------------------------------- internals
def _usable(info: dict[str, Any]) -> dict[str, Any]:
    """``info`` when the fields recovery reads have their types; UserError otherwise."""
    files = info.get("relative_file_paths") or []
    if not isinstance(files, list) or not all(isinstance(f, str) for f in files):
        raise UserError("relative_file_paths is malformed")
    if not isinstance(info.get("topics_with_message_count") or [], list):
        raise UserError("topics_with_message_count is malformed")
    if not isinstance(info.get("storage_identifier", "mcap"), str):
        raise UserError("storage_identifier is malformed")
    return info


def _remove_writer_leftovers(bag_dir: Path) -> None:
    """Temporary files BagWriter may leave when killed between two steps."""
    for tmp in [
        *bag_dir.glob(".*.metadata.yaml"),
        *bag_dir.glob(".*.metadata.yaml.tmp"),
        bag_dir / (METADATA_FILE + ".tmp"),
    ]:
        tmp.unlink(missing_ok=True)
    for sub in bag_dir.iterdir():
        if sub.is_dir() and split_index(sub.name + ".mcap") >= 0 and not any(sub.iterdir()):
            sub.rmdir()


def _spec(
    channel: Channel, schema: Schema | None, old_topics: dict[str, dict[str, Any]]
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
    """Figures of a closed file whose every chunk is good, or None when it needs a rewrite."""
    with McapFile(file) as mfile:
        summary = mfile.summary
        if mfile.status != "closed" or summary is None:
            return None
        if any(block.damage is not None for block in mfile.blocks()):
            return None
        stats = FileStats(file.name)
        by_id = summary.channels
        st = summary.statistics
        if st is None:
            return None
        for cid, n in st.channel_message_counts.items():
            if cid in by_id and n:
                topic = by_id[cid].topic
                stats.topic_counts[topic] = stats.topic_counts.get(topic, 0) + n
        stats.message_count = st.message_count
        if st.message_count:
            stats.start_ns, stats.end_ns = st.message_start_time, st.message_end_time
        specs = [_spec(ch, summary.schemas.get(ch.schema_id), {}) for ch in by_id.values()]
    return stats, specs


class _Rewriter:
    """Copies the good records of a damaged file into a new file of the same name."""

    def __init__(
        self, bag_dir: Path, stem: str, old_topics: dict[str, dict[str, Any]], report: FileReport
    ) -> None:
        self.bag_dir, self.stem, self.old_topics, self.report = bag_dir, stem, old_topics, report
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.specs: dict[int, TopicSpec] = {}
        self.out: StorageFile | None = None
        self.compression = "none"

    def take(self, records: list[Any]) -> None:
        for rec in records:
            if isinstance(rec, Schema):
                self.schemas[rec.id] = rec
            elif isinstance(rec, Channel):
                self.channels[rec.id] = rec
            elif isinstance(rec, Message):
                channel = self.channels.get(rec.channel_id)
                if channel is None:
                    self.report.orphan_messages += 1
                    continue
                if rec.channel_id not in self.specs:
                    self.specs[rec.channel_id] = _spec(
                        channel, self.schemas.get(channel.schema_id), self.old_topics
                    )
                if self.out is None:
                    self.out = StorageFile(self.bag_dir, self.stem, self.compression)
                self.out.add(self.specs[rec.channel_id])
                self.out.write(channel.topic, rec.log_time, rec.data)


def _rewrite(
    bag_dir: Path, file: Path, old_topics: dict[str, dict[str, Any]], keep_backup: bool
) -> tuple[FileReport, FileStats | None, list[TopicSpec]]:
    backup = file.with_name(file.name + BACKUP_SUFFIX)
    if backup.exists():
        raise UserError(f"{backup} exists (an earlier recovery?); move it away and retry")
    file.replace(backup)
    report = FileReport(file.name, "recovered", backup=backup)
    rewriter = _Rewriter(bag_dir, file.stem, old_topics, report)
    try:
        with McapFile(backup, name=file.name) as mfile:
            if mfile.summary is not None:  # closed: the schemas and channels are all known
                rewriter.take([*mfile.summary.schemas.values(), *mfile.summary.channels.values()])
            elif mfile.status == "summary damaged":
                report.damage.append(ChunkDamage(file.name, 0, 0, mfile.problem, kind="summary"))
            for block in mfile.blocks():
                if block.damage is not None:
                    report.damage.append(block.damage)
                    continue
                if rewriter.out is None and block.compression:
                    rewriter.compression = "zstd"
                rewriter.take(block.records)
            if mfile.tail_offset < mfile.size:
                report.lost_bytes = mfile.size - mfile.tail_offset
                report.lost_record = record_name(mfile.tail_opcode)
                report.lost_messages_unknown = mfile.tail_opcode in _LOSES_MESSAGES
        stats = rewriter.out.close() if rewriter.out is not None else None
    except BaseException:
        if rewriter.out is not None:
            rewriter.out.abort()
            rewriter.out.path.unlink(missing_ok=True)
        backup.replace(file)
        raise
    if stats is None:
        report.status = "empty"
    report.topic_counts = dict(stats.topic_counts) if stats else {}
    if not keep_backup:
        backup.unlink()
        report.backup = None
    return report, stats, list(rewriter.specs.values())


def _verify(bag_dir: Path, stats: list[FileStats]) -> dict[str, int]:
    """Read the restored bag back (every chunk checked) and compare its counts per topic."""
    from road_id.io.bags.reader import read_messages

    expected: dict[str, int] = {}
    for s in stats:
        for topic, n in s.topic_counts.items():
            expected[topic] = expected.get(topic, 0) + n
    counts: dict[str, int] = {}

    def damaged(d: ChunkDamage) -> None:
        raise UserError(f"the recovered bag {bag_dir} does not read back: {d.describe()}")

    for topic, *_ in read_messages(bag_dir, on_damage=damaged):
        counts[topic] = counts.get(topic, 0) + 1
    counts = {t: counts.get(t, 0) for t in set(counts) | set(expected)}
    if counts != {t: expected.get(t, 0) for t in counts}:
        raise UserError(f"the recovered bag {bag_dir} reads back {counts}, expected {expected}")
    return counts
