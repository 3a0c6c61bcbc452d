"""Read one MCAP file chunk by chunk, every chunk checked; damage is reported, never raised.

An MCAP file (see the MCAP specification) is a data section of records, mostly chunks
(compressed groups of schema, channel and message records, each with the CRC-32 of its
uncompressed content), then a summary (schemas, channels, statistics, one index entry per
chunk) and a footer holding the summary's CRC. :class:`McapFile` reads it with the
public ``mcap`` API (``StreamReader`` for single records, ``breakup_chunk`` with CRC
validation, ``make_reader(...).get_summary()``):

* a **closed** file (footer present, summary CRC good) is read through its chunk index,
  so a damaged chunk is skipped and the next one is found from the index;
* an **unclosed** file (no footer: the writer was killed) or one whose summary is damaged
  is walked record by record from the start. A record that does not parse is skipped by
  searching forward for the next chunk that parses and passes its CRC; what cannot be
  resynchronised at the end is the truncated tail.

Each damaged chunk becomes a :class:`ChunkDamage` (file, byte offset, length, declared
log-time range, reason). A chunk written without a CRC (rosbag2's default, old rosbags
files) cannot be checked: :attr:`McapFile.unchecked_chunks` counts them.
"""

from __future__ import annotations

import bisect
import heapq
import io
import mmap
import struct
import zlib
from collections.abc import Callable, Collection, Iterator
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, Message, Schema
from mcap.stream_reader import CRCValidationError, StreamReader, breakup_chunk

from road_id.errors import UserError

MAGIC = b"\x89MCAP0\r\n"
_HEAD = struct.Struct("<BQ")  # record opcode and length
_FOOTER = struct.Struct("<BQQQI")  # opcode, length, summary start, offsets start, crc
_FOOTER_SIZE = _FOOTER.size  # 29 bytes, followed by the closing magic
_MIN_CHUNK = 8 + 8 + 8 + 4 + 4 + 8  # a chunk record's fixed fields (bytes)
_KNOWN = {int(op) for op in Opcode}


@dataclass(frozen=True)
class ChunkDamage:
    """A chunk (or a stretch of bytes) of an MCAP file that could not be read."""

    file: str  #: file name
    offset: int  #: byte offset of the chunk record in the file
    length: int  #: bytes skipped
    reason: str
    start_ns: int = 0  #: declared first log time (ns since epoch); 0 = unknown
    end_ns: int = 0  #: declared last log time (ns); 0 = unknown
    kind: str = "chunk"  #: 'chunk', or 'summary' (the file was read without its index)

    def describe(self) -> str:
        """One line: which file, where, which time range, why."""
        if self.kind == "summary":
            return f"{self.file}: {self.reason}; its chunks were read without the index"
        span = ""
        if self.start_ns and self.end_ns >= self.start_ns:
            t0 = datetime.fromtimestamp(self.start_ns / 1e9, timezone.utc)
            span = (
                f", log time {t0:%Y-%m-%d %H:%M:%S.%f}"[:-3]
                + f" UTC + {(self.end_ns - self.start_ns) / 1e9:.3f} s"
            )
        return (
            f"{self.file}: damaged chunk at byte {self.offset} ({self.length} bytes{span}) "
            f"skipped, its messages are missing: {self.reason}"
        )


@dataclass
class Block:
    """One unit of the data section: a good chunk's (or a lone record's) records, or damage."""

    offset: int
    records: list[Any] = field(default_factory=list)  #: Schema, Channel and Message records
    start_ns: int = 0  #: declared first log time
    damage: ChunkDamage | None = None
    compression: str = ""  #: the chunk's ('' = none)


def _reason(exc: BaseException) -> str:
    if isinstance(exc, CRCValidationError):
        return f"CRC mismatch (stored {exc.expected:08x}, computed {exc.actual:08x})"
    text = str(exc).strip()
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def _parse_one(buf: bytes | memoryview) -> Any:
    """Parse the single record ``buf`` holds (opcode, length, content) with mcap."""
    return next(iter(StreamReader(io.BytesIO(buf), skip_magic=True, emit_chunks=True).records))


class McapFile:
    """One MCAP file opened for checked reading (a context manager).

    Attributes set on opening: ``status`` is ``'closed'``, ``'unclosed'`` (no footer) or
    ``'summary damaged'``; ``summary`` is mcap's Summary of a closed file, else None.
    Set while :meth:`blocks` runs: ``chunks`` (good ones), ``unchecked_chunks`` (no CRC),
    ``tail_offset`` / ``tail_opcode`` (where an unclosed file's incomplete tail begins).
    """

    def __init__(self, path: Path, name: str | None = None) -> None:
        self.path = Path(path)
        self.name = name or self.path.name  #: the name damage reports use
        try:
            self._fh = self.path.open("rb")
        except OSError as exc:
            raise UserError(f"cannot read {self.path}: {exc.strerror or exc}") from None
        self.size = self.path.stat().st_size
        self._mm: Any = (
            mmap.mmap(self._fh.fileno(), 0, access=mmap.ACCESS_READ) if self.size else b""
        )
        self.summary: Any = None
        self.status, self.problem = self._read_summary()
        self.chunks = 0
        self.unchecked_chunks = 0
        self.tail_offset = self.size
        self.tail_opcode: int | None = None

    # ------------------------------------------------------------------ opening
    def _read_summary(self) -> tuple[str, str]:
        mm, size = self._mm, self.size
        if size < 2 * len(MAGIC) + _FOOTER_SIZE or mm[size - len(MAGIC) :] != MAGIC:
            return "unclosed", "no footer (the file was not closed)"
        op, length, start, _offsets, crc = _FOOTER.unpack_from(mm, size - 8 - _FOOTER_SIZE)
        if op != Opcode.FOOTER or length != _FOOTER_SIZE - 9 or start >= size:
            return "summary damaged", "the footer is damaged"
        if start == 0:
            return "summary damaged", "the file has no summary"
        if crc and zlib.crc32(mm[start : size - 12]) != crc:
            return "summary damaged", "the summary fails its CRC"
        try:
            self._fh.seek(0)
            self.summary = make_reader(self._fh).get_summary()
        except Exception as exc:  # noqa: BLE001 - any parse failure means a damaged summary
            return "summary damaged", f"the summary does not parse ({_reason(exc)})"
        if self.summary is None:
            return "summary damaged", "the summary is missing"
        return "closed", ""

    def close(self) -> None:
        """Close the file (and its memory map)."""
        if isinstance(self._mm, mmap.mmap):
            self._mm.close()
        self._fh.close()

    def __enter__(self) -> McapFile:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()

    # ------------------------------------------------------------------ blocks
    def blocks(self) -> Iterator[Block]:
        """Every chunk of the data section in order: its records, or its damage."""
        summary = self.summary
        indexed = self.status == "closed" and (
            summary.chunk_indexes
            or summary.statistics is None
            or summary.statistics.message_count == 0
        )
        yield from (self._indexed() if indexed else self._walk())

    def _chunk_block(self, offset: int, end: int) -> Block:
        """Read and check the chunk record at ``offset`` (ending at ``end``)."""
        try:
            chunk = _parse_one(self._mm[offset:end])
            if not isinstance(chunk, Chunk):
                raise ValueError(f"expected a chunk record, found {type(chunk).__name__}")
        except Exception as exc:  # noqa: BLE001 - a record that does not parse is damage
            return Block(offset, damage=ChunkDamage(self.name, offset, end - offset, _reason(exc)))
        try:
            records = breakup_chunk(chunk, validate_crc=True)
        except Exception as exc:  # noqa: BLE001 - zstd/lz4/CRC/struct errors alike
            return Block(
                offset,
                start_ns=chunk.message_start_time,
                damage=ChunkDamage(
                    self.name,
                    offset,
                    end - offset,
                    _reason(exc),
                    chunk.message_start_time,
                    chunk.message_end_time,
                ),
            )
        self.chunks += 1
        self.unchecked_chunks += chunk.uncompressed_crc == 0
        return Block(offset, records, chunk.message_start_time, compression=chunk.compression)

    def _indexed(self) -> Iterator[Block]:
        for ci in sorted(
            self.summary.chunk_indexes, key=lambda c: (c.message_start_time, c.chunk_start_offset)
        ):
            start, end = ci.chunk_start_offset, ci.chunk_start_offset + ci.chunk_length
            if end > self.size:
                yield Block(
                    start,
                    damage=ChunkDamage(
                        self.name,
                        start,
                        ci.chunk_length,
                        "the chunk lies beyond the end of file",
                        ci.message_start_time,
                        ci.message_end_time,
                    ),
                )
                continue
            block = self._chunk_block(start, end)
            # the index's times are covered by the summary CRC, the record's are not
            block.start_ns = ci.message_start_time
            if block.damage is not None:
                block.damage = ChunkDamage(
                    self.name,
                    start,
                    ci.chunk_length,
                    block.damage.reason,
                    ci.message_start_time,
                    ci.message_end_time,
                )
            yield block

    def _walk(self) -> Iterator[Block]:
        mm, size = self._mm, self.size
        pos = len(MAGIC)
        if size < pos:
            self.tail_offset = 0  # killed before the header reached the disk
            return
        if mm[:pos] != MAGIC:
            yield Block(0, damage=ChunkDamage(self.name, 0, pos, "no MCAP magic at the start"))
        while pos + _HEAD.size <= size:
            op, length = _HEAD.unpack_from(mm, pos)
            end = pos + _HEAD.size + length
            if end > size or (op not in _KNOWN and op < 0x80) or op == 0:
                found = self._resync(pos + 1)
                if found is None:
                    break  # the incomplete tail
                yield Block(
                    pos,
                    damage=ChunkDamage(
                        self.name, pos, found - pos, "unreadable bytes (a damaged record)"
                    ),
                )
                pos = found
                continue
            if op == Opcode.CHUNK:
                block = self._chunk_block(pos, end)
                yield block
                if block.damage is not None:
                    # its length field may be what is damaged: find the next good chunk
                    found = self._resync(pos + 1)
                    if found is None:
                        pos = end
                        break
                    pos = found
                    continue
            elif op in (Opcode.SCHEMA, Opcode.CHANNEL, Opcode.MESSAGE):
                try:
                    record = _parse_one(mm[pos:end])
                except Exception as exc:  # noqa: BLE001
                    yield Block(pos, damage=ChunkDamage(self.name, pos, end - pos, _reason(exc)))
                else:
                    yield Block(pos, [record], getattr(record, "log_time", 0))
            elif op == Opcode.FOOTER or op == Opcode.DATA_END and self.status != "unclosed":
                pos = size  # a closed file's summary follows: done
                break
            pos = end
        if pos < size:
            self.tail_offset = pos
            self.tail_opcode = mm[pos] if pos < size else None

    def _resync(self, start: int) -> int | None:
        """Offset of the next chunk after ``start`` that parses and passes its CRC."""
        mm, size = self._mm, self.size
        pos = start
        while True:
            pos = mm.find(bytes([Opcode.CHUNK]), pos, size - _HEAD.size)
            if pos < 0:
                return None
            length = _HEAD.unpack_from(mm, pos)[1]
            if _MIN_CHUNK <= length <= size - pos - _HEAD.size:
                try:
                    chunk = _parse_one(mm[pos : pos + _HEAD.size + length])
                    # a chunk without CRC is taken when its records parse
                    if isinstance(chunk, Chunk) and breakup_chunk(chunk, validate_crc=True):
                        return pos
                except Exception:  # noqa: BLE001 - not a chunk here: keep searching
                    pass
            pos += 1


@dataclass
class FileMessages:
    """What :func:`iter_messages` found besides the messages."""

    damage: list[ChunkDamage] = field(default_factory=list)
    orphans: int = 0  #: messages whose channel record was lost


def iter_messages(
    mfile: McapFile,
    on_damage: Callable[[ChunkDamage], None],
    topics: Collection[str] | None = None,
    found: FileMessages | None = None,
) -> Iterator[tuple[Channel, Schema | None, Message]]:
    """Messages of one file in log-time order (ties in file order), damaged chunks skipped.

    ``on_damage`` is called once per damaged chunk; ``topics`` restricts by channel topic.
    """
    found = found if found is not None else FileMessages()
    summary = mfile.summary
    schemas: dict[int, Schema] = dict(summary.schemas) if summary is not None else {}
    channels: dict[int, Channel] = dict(summary.channels) if summary is not None else {}
    pending: list[Message] = []  # sorted by log time; all >= the last emitted
    for block in mfile.blocks():
        if block.damage is not None:
            found.damage.append(block.damage)
            on_damage(block.damage)
            continue
        new: list[Message] = []
        for rec in block.records:
            if isinstance(rec, Schema):
                schemas[rec.id] = rec
            elif isinstance(rec, Channel):
                channels[rec.id] = rec
            elif isinstance(rec, Message):
                channel = channels.get(rec.channel_id)
                if channel is None:
                    found.orphans += 1
                elif topics is None or channel.topic in topics:
                    new.append(rec)
        new.sort(key=_log_time)  # stable: ties keep file order
        # what is older than this chunk's start cannot be preceded by anything later
        cut = bisect.bisect_left(pending, block.start_ns, key=_log_time)
        for message in pending[:cut]:
            yield _emit(message, channels, schemas)
        del pending[:cut]
        if pending and new and new[0].log_time < pending[-1].log_time:  # chunks overlap
            pending = list(heapq.merge(pending, new, key=_log_time))
        else:
            pending.extend(new)
    for message in pending:
        yield _emit(message, channels, schemas)


def _log_time(message: Message) -> int:
    return message.log_time


def _emit(
    message: Message, channels: dict[int, Channel], schemas: dict[int, Schema]
) -> tuple[Channel, Schema | None, Message]:
    channel = channels[message.channel_id]
    return channel, schemas.get(channel.schema_id), message


def record_name(opcode: int | None) -> str:
    """Name an opcode's record (``'a chunk record'``), for reports of what a lost tail began."""
    if opcode is None:
        return "a partial record"
    try:
        return "a " + Opcode(opcode).name.lower().replace("_", " ") + " record"
    except ValueError:
        return f"an unknown record (opcode 0x{opcode:02x})"
