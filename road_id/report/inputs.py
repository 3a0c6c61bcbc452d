"""What a report is made from, loaded by file kind (profile CSVs; bag folders)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from road_id.errors import UserError
from road_id.io.profile_csv import read_profile_csv


@dataclass(frozen=True)
class ReportInput:
    """What a report is made from: distance (m), estimated and (optionally) true tracks (m).

    A profile CSV whose left/right tracks were not separated gives the estimate's average
    (``avg``) alone (see :meth:`road_id.io.profile_csv.ProfileTable.index_tracks`).
    """

    source: str
    distance_m: np.ndarray
    estimate: dict[str, np.ndarray]
    truth: dict[str, np.ndarray] | None


def _read_csv_input(path: Path) -> ReportInput:
    table = read_profile_csv(path)
    return ReportInput(
        source=str(path),
        distance_m=table.distance_m,
        estimate=table.index_tracks(),
        truth=table.truth_tracks(),
    )


# File suffix -> reader. Bag input (a reader for .mcap / rosbag2 folders) goes here.
INPUT_READERS: dict[str, Callable[[Path], ReportInput]] = {".csv": _read_csv_input}


def load_report_input(path: str | Path) -> ReportInput:
    """Load a report input file (a profile CSV); bags are read by the caller (road_id.cli)."""
    p = Path(path)
    if not p.exists():
        raise UserError(f"input {p} does not exist")
    reader = INPUT_READERS.get(p.suffix.lower())
    if reader is None:
        raise UserError(
            f"input {p}: cannot read this kind of file yet "
            f"(readable: {', '.join(sorted(INPUT_READERS))})"
        )
    return reader(p)
