"""Profile and segment CSV files.

Profile CSV: a header line, then one row per sample; ``#`` lines and blank lines are
skipped. Columns (elevations in m, up; distance in m along the travelled path):

- ``distance_m`` (required, strictly increasing);
- the profile: ``left_m`` and ``right_m`` (wheel tracks; optionally ``avg_m``, their
  average as estimated), or ``elevation_m`` (one track), or ``avg_m`` alone;
- optional ground truth, same naming with a ``truth_`` prefix: ``truth_left_m``,
  ``truth_right_m``, ``truth_avg_m``, ``truth_elevation_m``;
- optional ``tracks_separable`` (the same 1 or 0 on every row): whether ``left_m`` and
  ``right_m`` were identified as two tracks (1) or are the axle average written under both
  names (0: identification without roll cannot separate them). ``road-id identify`` writes
  it. Without the column, ``left_m`` and ``right_m`` identical at every sample count as 0.
  Roughness indices of a profile with 0 are the HRI of the average only
  (:meth:`ProfileTable.index_tracks`), never left/right rows under a track's name;
- any other columns are allowed and read if numeric (e.g. ``time_s``).

An empty field or ``nan`` in an elevation column is missing data (kept as NaN).
This is the layout ``road-id identify`` writes and ``road-id iri`` / ``road-id report`` read.

Segment CSV: ``start_m, end_m, track, iri_m_per_km, gd_n0_m3, iso_class, valid_fraction``,
numbers formatted by :func:`format_segment_row` (the HTML report shows the same strings).
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from road_id.axis import check_increasing_axis
from road_id.errors import UserError, shown
from road_id.model.iso8608 import CLASSES
from road_id.roughness import TRACK_NAMES, SegmentRoughness

DISTANCE_COLUMN = "distance_m"
# Column name -> track name (as road_id.roughness.segment_roughness takes them).
TRACK_COLUMNS = {"left_m": "left", "right_m": "right", "avg_m": "avg", "elevation_m": "single"}
TRUTH_PREFIX = "truth_"
SEPARABLE_COLUMN = "tracks_separable"

SEGMENT_COLUMNS = (
    "start_m",
    "end_m",
    "track",
    "iri_m_per_km",
    "gd_n0_m3",
    "iso_class",
    "valid_fraction",
)
_SEGMENT_FORMATS = {
    "start_m": "{:.3f}",
    "end_m": "{:.3f}",
    "iri_m_per_km": "{:.4f}",
    "gd_n0_m3": "{:.4e}",
    "valid_fraction": "{:.3f}",
}


@dataclass(frozen=True)
class ProfileTable:
    """A profile CSV: ``distance_m`` (m) and every numeric column by its header name."""

    path: str
    distance_m: np.ndarray
    columns: dict[str, np.ndarray] = field(default_factory=dict)

    def _tracks(self, prefix: str) -> dict[str, np.ndarray]:
        found = {
            track: self.columns[prefix + col]
            for col, track in TRACK_COLUMNS.items()
            if prefix + col in self.columns
        }
        what = "truth columns" if prefix else "columns"
        if "single" in found and len(found) > 1:
            raise UserError(
                f"{self.path}: {what} have both {prefix}elevation_m and "
                f"{prefix}left_m/{prefix}right_m/{prefix}avg_m; give one profile layout"
            )
        if ("left" in found) != ("right" in found):
            have, miss = ("left_m", "right_m") if "left" in found else ("right_m", "left_m")
            raise UserError(f"{self.path}: column {prefix}{have} needs {prefix}{miss} as well")
        return found

    def estimate_tracks(self) -> dict[str, np.ndarray]:
        """Profile tracks (``left``/``right``/``avg`` or ``single``) from un-prefixed columns."""
        found = self._tracks("")
        if not found:
            raise UserError(
                f"{self.path}: no profile columns; need 'elevation_m' or 'left_m,right_m' "
                f"(optionally 'avg_m'); found {shown(self.columns) or 'none'}"
            )
        return found

    @property
    def tracks_separable(self) -> bool:
        """Whether ``left_m``/``right_m`` are two separately identified tracks (module docstring).

        True for a file without ``left_m``/``right_m`` (nothing to separate).
        """
        flag = self.columns.get(SEPARABLE_COLUMN)
        if flag is not None:
            values = set(np.unique(flag).tolist())
            if values not in ({0.0}, {1.0}):
                raise UserError(
                    f"{self.path}: column {SEPARABLE_COLUMN} must be 1 or 0, the "
                    f"same on every row; found {sorted(values)}"
                )
            return values == {1.0}
        left, right = self.columns.get("left_m"), self.columns.get("right_m")
        if left is None or right is None:
            return True
        return not np.array_equal(left, right, equal_nan=True)

    def index_tracks(self) -> dict[str, np.ndarray]:
        """Tracks for roughness indices: :meth:`estimate_tracks`, or the axle average alone.

        Only the axle average (``avg``, from ``avg_m`` or ``(left_m + right_m) / 2``) when the
        tracks were not separated.
        """
        found = self.estimate_tracks()
        if "left" not in found or self.tracks_separable:
            return found
        return {"avg": found["avg"] if "avg" in found else 0.5 * (found["left"] + found["right"])}

    def truth_tracks(self) -> dict[str, np.ndarray] | None:
        """Ground-truth tracks from the ``truth_`` columns, or None when the file has none."""
        return self._tracks(TRUTH_PREFIX) or None


def _parse_float(text: str) -> float:
    t = text.strip()
    if t == "" or t.lower() in ("nan", "na"):
        return math.nan
    return float(t)


def read_profile_csv(path: str | Path) -> ProfileTable:
    """Read a profile CSV (layout in the module docstring); errors name the file and line."""
    p = Path(path)
    try:
        handle = p.open(newline="", encoding="utf-8-sig")  # -sig: a spreadsheet's BOM
    except OSError as exc:
        raise UserError(f"cannot read profile {p}: {exc.strerror or exc}") from None
    with handle:
        reader = csv.reader(handle)
        header: list[str] | None = None
        header_line = 0
        rows: list[tuple[int, list[str]]] = []
        try:
            for fields in reader:
                if (
                    not fields
                    or all(not f.strip() for f in fields)
                    or fields[0].lstrip().startswith("#")
                ):
                    continue
                if header is None:
                    header = [f.strip() for f in fields]
                    header_line = reader.line_num
                    continue
                rows.append((reader.line_num, fields))
        except (csv.Error, UnicodeDecodeError) as exc:
            raise UserError(
                f"{p} line {reader.line_num + 1}: not a readable CSV line ({exc})"
            ) from None
    if header is None:
        raise UserError(f"{p}: empty file, expected a header line with '{DISTANCE_COLUMN}'")
    dup = sorted({h for h in header if header.count(h) > 1})
    if dup:
        raise UserError(f"{p} line {header_line}: duplicate column name(s) {shown(dup)}")
    if DISTANCE_COLUMN not in header:
        raise UserError(
            f"{p} line {header_line}: no '{DISTANCE_COLUMN}' column (header: {shown(header)})"
        )
    if len(rows) < 2:
        raise UserError(f"{p}: needs at least 2 data rows, found {len(rows)}")

    known = (
        {DISTANCE_COLUMN, SEPARABLE_COLUMN}
        | set(TRACK_COLUMNS)
        | {TRUTH_PREFIX + c for c in TRACK_COLUMNS}
    )
    values = np.full((len(rows), len(header)), math.nan)
    non_numeric: set[int] = set()
    for r, (line, fields) in enumerate(rows):
        if len(fields) != len(header):
            raise UserError(f"{p} line {line}: {len(fields)} fields, the header has {len(header)}")
        for c, text in enumerate(fields):
            try:
                values[r, c] = _parse_float(text)
            except ValueError:
                if header[c] in known:
                    raise UserError(
                        f"{p} line {line}: column {header[c]} is not a number: {text.strip()!r}"
                    ) from None
                non_numeric.add(c)
    dist = values[:, header.index(DISTANCE_COLUMN)]
    check_increasing_axis(dist, DISTANCE_COLUMN, lambda i: f"{p} line {rows[i][0]}")
    columns = {
        name: values[:, c].copy()
        for c, name in enumerate(header)
        if name != DISTANCE_COLUMN and c not in non_numeric
    }
    return ProfileTable(path=str(p), distance_m=dist.copy(), columns=columns)


def write_profile_csv(
    path: str | Path, distance_m: np.ndarray, columns: Mapping[str, np.ndarray]
) -> Path:
    """Write ``distance_m`` and the named columns (m) with 6 decimals (um); NaN as ``nan``."""
    p = Path(path)
    dist = np.asarray(distance_m, dtype=float)
    cols = {k: np.asarray(v, dtype=float) for k, v in columns.items()}
    for k, v in cols.items():
        if v.shape != dist.shape:
            raise UserError(
                f"column {k} has {v.size} values but {DISTANCE_COLUMN} has {dist.size}"
            )
    p.parent.mkdir(parents=True, exist_ok=True)
    data = np.column_stack([dist, *cols.values()]) if cols else dist[:, None]
    with p.open("w", newline="", encoding="utf-8") as handle:
        handle.write(",".join([DISTANCE_COLUMN, *cols]) + "\n")
        np.savetxt(handle, data, fmt="%.6f", delimiter=",")
    return p


def format_segment_row(seg: SegmentRoughness) -> list[str]:
    """Format one segment row as strings in :data:`SEGMENT_COLUMNS` order (CSV and HTML)."""
    out = []
    for col in SEGMENT_COLUMNS:
        value = getattr(seg, col)
        fmt = _SEGMENT_FORMATS.get(col)
        out.append(fmt.format(value) if fmt else str(value))
    return out


def write_segments_csv(path: str | Path, segments: Iterable[SegmentRoughness]) -> Path:
    """Write segment rows (see :data:`SEGMENT_COLUMNS`) to ``path``."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    with p.open("w", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle, lineterminator="\n")
        writer.writerow(SEGMENT_COLUMNS)
        for seg in segments:
            writer.writerow(format_segment_row(seg))
    return p


def read_segments_csv(path: str | Path) -> list[SegmentRoughness]:
    """Read a segment CSV of :func:`write_segments_csv` (``valid_fraction`` may be absent)."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise UserError(f"cannot read segments {p}: {exc}") from None
    reader = csv.reader(text.splitlines())
    header = next(reader, None)
    required = SEGMENT_COLUMNS[:-1]
    if header is None or [h.strip() for h in header[: len(required)]] != list(required):
        raise UserError(f"{p} line 1: expected the columns {', '.join(SEGMENT_COLUMNS)}")
    header = [h.strip() for h in header]
    out = []
    for fields in reader:
        line = reader.line_num
        if not fields:
            continue
        if len(fields) != len(header):
            raise UserError(f"{p} line {line}: {len(fields)} fields, the header has {len(header)}")
        row = dict(zip(header, (f.strip() for f in fields)))
        try:
            nums = {k: float(row[k]) for k in ("start_m", "end_m", "iri_m_per_km", "gd_n0_m3")}
            valid = float(row.get("valid_fraction", "1"))
        except ValueError as exc:
            raise UserError(f"{p} line {line}: {exc}") from None
        if row["track"] not in TRACK_NAMES:
            raise UserError(f"{p} line {line}: unknown track {row['track']!r}")
        if row["iso_class"] not in CLASSES:
            raise UserError(f"{p} line {line}: unknown ISO class {row['iso_class']!r}")
        out.append(
            SegmentRoughness(
                track=row["track"], iso_class=row["iso_class"], valid_fraction=valid, **nums
            )
        )
    return out
