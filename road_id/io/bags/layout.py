"""Open a bag directory as a reader needs it.

A checked metadata.yaml, its files, and whether the recording was closed.

``metadata.yaml`` is validated field by field (a wrong type is a UserError naming the
field, never a TypeError). A recording that did not end with ``close()`` is recognised by
an MCAP file without footer or an MCAP file that metadata.yaml does not list (the writer
lists a file once it is closed); :func:`unclosed_error` then says how many messages
``road-id bag recover`` can restore.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rosbags.interfaces import Qos

from road_id.errors import UserError
from road_id.io.bags.chunks import McapFile, iter_messages
from road_id.io.bags.metadata import METADATA_FILE, load_metadata, split_index
from road_id.io.bags.qos import parse_offered_qos

STORAGES = ("mcap", "sqlite3")


@dataclass
class BagLayout:
    """The files and declared topics of a bag directory."""

    path: Path
    storage: str
    files: list[Path]  #: listed storage files, in order
    unlisted: list[Path] = field(default_factory=list)  #: .mcap files metadata.yaml omits
    unclosed: list[Path] = field(default_factory=list)  #: listed MCAP files without footer
    topic_types: dict[str, str] = field(default_factory=dict)
    topic_hashes: dict[str, str] = field(default_factory=dict)
    topic_qos: dict[str, tuple[Qos, ...]] = field(default_factory=dict)
    ros_distro: str = ""


def _field(
    info: Mapping[str, Any],
    name: str,
    kind: type | tuple[type, ...],
    path: Path,
    default: Any = None,
) -> Any:
    value = info.get(name, default)
    if value is None and default is None:
        return None
    if not isinstance(value, kind) or isinstance(value, bool) and kind is not bool:
        raise UserError(
            f"{path}: field '{name}' is malformed (got {value!r}); the file is "
            "damaged (if the recording crashed, 'road-id bag recover' rewrites it)"
        )
    return value


def _mcap_files(path: Path) -> list[Path]:
    return sorted(path.glob("*.mcap"), key=lambda p: (split_index(p), p.name))


def open_layout(bag_dir: str | Path, *, check_closed: bool = True) -> BagLayout:
    """Open the bag at ``bag_dir``.

    UserError when it is not a bag, its metadata.yaml is malformed, a listed file is missing, or
    (``check_closed``) the recording was not closed.
    """
    path = Path(bag_dir)
    if not path.is_dir():
        raise UserError(f"{path} is not a bag directory")
    meta_path = path / METADATA_FILE
    if not meta_path.is_file():
        if _mcap_files(path):
            raise unclosed_error(BagLayout(path, "mcap", [], unlisted=_mcap_files(path)))
        raise UserError(f"{path} is not a rosbag2 bag: no {METADATA_FILE}")
    info = load_metadata(path)
    storage = _field(info, "storage_identifier", str, meta_path, "")
    if storage not in STORAGES:
        raise UserError(
            f"{meta_path}: storage_identifier {storage!r} is not one of {', '.join(STORAGES)}"
        )
    names = _field(info, "relative_file_paths", list, meta_path, [])
    files = []
    for name in names:
        if not isinstance(name, str) or not name:
            raise UserError(f"{meta_path}: relative_file_paths holds {name!r}, not a file name")
        file = path / Path(name).name
        if not file.is_file():
            raise UserError(f"{path}: metadata.yaml lists {file.name}, which is missing")
        files.append(file)
    layout = BagLayout(path, storage, files)
    layout.ros_distro = str(_field(info, "ros_distro", str, meta_path, ""))
    for entry in _field(info, "topics_with_message_count", list, meta_path, []):
        meta = entry.get("topic_metadata") if isinstance(entry, dict) else None
        if (
            not isinstance(meta, dict)
            or not isinstance(meta.get("name"), str)
            or not isinstance(meta.get("type"), str)
        ):
            raise UserError(
                f"{meta_path}: a topics_with_message_count entry is malformed "
                f"(needs topic_metadata with name and type): {entry!r}"[:300]
            )
        layout.topic_types[meta["name"]] = meta["type"]
        layout.topic_hashes[meta["name"]] = str(meta.get("type_description_hash") or "")
        try:
            layout.topic_qos[meta["name"]] = tuple(
                parse_offered_qos(meta.get("offered_qos_profiles"))
            )
        except UserError as exc:
            raise UserError(f"{meta_path}: topic {meta['name']}: {exc}") from None
    if storage == "mcap":
        listed = {f.name for f in files}
        layout.unlisted = [f for f in _mcap_files(path) if f.name not in listed]
        for file in files:
            with McapFile(file) as mfile:
                if mfile.status == "unclosed":
                    layout.unclosed.append(file)
                elif mfile.summary is not None:  # topics metadata.yaml may not declare
                    for channel in mfile.summary.channels.values():
                        schema = mfile.summary.schemas.get(channel.schema_id)
                        layout.topic_types.setdefault(channel.topic, schema.name if schema else "")
        if check_closed and (layout.unlisted or layout.unclosed):
            raise unclosed_error(layout)
    return layout


def recoverable_counts(layout: BagLayout) -> tuple[int, int]:
    """Messages in the complete chunks of the unfinished files, and in the closed files."""
    open_files = set(layout.unclosed) | set(layout.unlisted)
    pending = closed = 0
    for file in [*layout.files, *layout.unlisted]:
        with McapFile(file) as mfile:
            if file in open_files or mfile.summary is None or mfile.summary.statistics is None:
                pending += sum(1 for _ in iter_messages(mfile, lambda _d: None))
            else:
                closed += mfile.summary.statistics.message_count
    return pending, closed


def unclosed_error(layout: BagLayout) -> UserError:
    """Build the error for a recording that was not closed, with what recovery can restore."""
    pending, closed = recoverable_counts(layout)
    parts = []
    if layout.unlisted:
        parts.append(
            f"{', '.join(f.name for f in layout.unlisted)} not listed in {METADATA_FILE}"
            if (layout.path / METADATA_FILE).is_file()
            else f"no {METADATA_FILE}"
        )
    if layout.unclosed:
        parts.append(f"{', '.join(f.name for f in layout.unclosed)} without summary")
    return UserError(
        f"bag {layout.path} was not closed (the recorder was killed or crashed, or is still "
        f"recording: {'; '.join(parts)}): {pending + closed} messages are recoverable "
        f"({pending} in complete chunks of the unfinished file(s)); run "
        f"'road-id bag recover {layout.path}'"
    )
