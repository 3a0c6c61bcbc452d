"""Copy a bag into a new one written by :class:`~road_id.io.bags.writer.BagWriter`.

Every message is read (chunks checked, see :mod:`road_id.io.bags.chunks`) and written
unchanged with its log time; topics keep their type, offered QoS and type hash, the
bag its ``custom_data``; each source file becomes one file of the copy. Chunks are
closed every ``chunk_s`` of log time (as a live recording closes them every second of
wall time), and every chunk then carries a CRC. Used to bring a bag written by another
writer (rosbag2 without chunk CRCs, older rosbags-written files) under checked reading:
``road-id bag copy SRC DST``.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path

from road_id.errors import UserError
from road_id.io.bags.chunks import ChunkDamage, McapFile, iter_messages
from road_id.io.bags.layout import open_layout
from road_id.io.bags.metadata import load_metadata
from road_id.io.bags.reader import bag_info, read_messages
from road_id.io.bags.writer import BagWriter, WriteSummary


def copy_bag(
    src: str | Path, dst: str | Path, *, compression: str | None = None, chunk_s: float = 1.0
) -> WriteSummary:
    """Write a copy of bag ``src`` at ``dst`` (which must not exist); see the module docstring.

    ``compression`` is ``'none'`` or ``'zstd'``; by default the source's (zstd if any of
    its chunks is compressed). A damaged source chunk is a UserError: a copy must not
    pass for complete.
    """
    src, dst = Path(src), Path(dst)
    info = bag_info(src)
    layout = open_layout(src)
    if compression is None:
        compression = "zstd" if info.chunk_compression else "none"
    custom = load_metadata(src).get("custom_data")
    custom = {str(k): str(v) for k, v in custom.items()} if isinstance(custom, dict) else None
    chunk_ns = int(chunk_s * 1e9)

    def damaged(d: ChunkDamage) -> None:
        raise UserError(
            f"cannot copy bag {src}: {d.describe()}; recover it first "
            f"('road-id bag recover {src}')"
        )

    writer = BagWriter(dst, compression=compression, chunk_interval_s=0, custom_data=custom)
    with writer:
        declared = {t.name: t for t in info.topics}
        order = [n for n in layout.topic_types if n in declared]  # metadata.yaml's order
        for topic in [declared[n] for n in order] + [
            t for t in info.topics if t.name not in order
        ]:
            writer.add_topic(
                topic.name,
                topic.msgtype,
                list(topic.offered_qos_profiles),
                topic.type_description_hash or None,
            )
        sources = (
            [_file_messages(src / f.name, damaged) for f in layout.files]
            if layout.storage == "mcap"
            else [read_messages(src)]
        )
        for k, messages in enumerate(sources):
            if k:
                writer.split()
            last_flush = None
            for topic, _msgtype, stamp, raw in messages:
                if last_flush is None:
                    last_flush = stamp
                elif chunk_ns and stamp - last_flush >= chunk_ns:
                    writer.flush()
                    last_flush = stamp
                writer.write(topic, stamp, raw)
    return writer.close()


def _file_messages(
    path: Path, on_damage: Callable[[ChunkDamage], None]
) -> Iterator[tuple[str, str, int, bytes]]:
    """Messages of one MCAP file, in log-time order."""
    with McapFile(path) as mfile:
        for channel, schema, message in iter_messages(mfile, on_damage):
            yield channel.topic, schema.name if schema else "", message.log_time, message.data
