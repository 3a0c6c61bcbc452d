"""Drive CSV files: what ``road-id simulate`` writes and ``road-id identify`` reads.

Columns written by :func:`write_drive_csv` (SI units, REP 103 body axes):

``time_s, distance_m, speed_mps`` (front-axle distance, 0 at the first sample),
``q_fl_m, q_fr_m, q_rl_m, q_rr_m`` (road under each tyre, the ground truth),
``accel_z_mps2`` (body-centroid vertical acceleration z5'', gravity removed),
``roll_acc_radps2, pitch_acc_radps2`` (z6'', z7''), ``gyro_x_radps, gyro_y_radps, gyro_z_radps``,
``imu_accel_x_mps2, imu_accel_y_mps2, imu_accel_z_mps2`` (IMU specific force, +g on z when level),
and, for a drive along a route, ``lat_deg, lon_deg`` (WGS 84 GPS fixes; empty between fixes).

Two input layouts are accepted for identification (any rate from 50 Hz, irregular stamps and
dropped rows are resampled, see :mod:`road_id.resampling`):

* body layout: ``time_s, speed_mps, accel_z_mps2, pitch_acc_radps2`` [, ``roll_acc_radps2``];
* IMU layout (no ``pitch_acc_radps2``), sensor frame (REP 145): ``time_s, speed_mps``,
  ``imu_accel_z_mps2`` (or ``accel_z_mps2``) as specific force with g, ``gyro_y_radps``
  [, ``gyro_x_radps``] and optionally ``imu_accel_x_mps2, imu_accel_y_mps2, gyro_z_radps``, which
  a sensor turned by the vehicle's ``imu.orientation_rpy_rad`` needs to be rotated into the body
  frame (:func:`imu_columns`); angular accelerations are derived from the rates.

``road-id simulate --layout imu`` writes only the IMU layout (with the truth columns).
"""

from __future__ import annotations

import csv
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from road_id.errors import UserError, shown
from road_id.model.simulation import Drive

IMU_FORCE_COLUMNS = ("imu_accel_x_mps2", "imu_accel_y_mps2", "imu_accel_z_mps2")
IMU_GYRO_COLUMNS = ("gyro_x_radps", "gyro_y_radps", "gyro_z_radps")
LAYOUTS = {
    "full": None,
    "imu": (
        "time_s",
        "distance_m",
        "speed_mps",
        "q_fl_m",
        "q_fr_m",
        "q_rl_m",
        "q_rr_m",
        *IMU_GYRO_COLUMNS,
        *IMU_FORCE_COLUMNS,
    ),
    "body": (
        "time_s",
        "distance_m",
        "speed_mps",
        "q_fl_m",
        "q_fr_m",
        "q_rl_m",
        "q_rr_m",
        "accel_z_mps2",
        "roll_acc_radps2",
        "pitch_acc_radps2",
    ),
}
DRIVE_COLUMNS = (
    "time_s",
    "distance_m",
    "speed_mps",
    "q_fl_m",
    "q_fr_m",
    "q_rl_m",
    "q_rr_m",
    "accel_z_mps2",
    "roll_acc_radps2",
    "pitch_acc_radps2",
    "gyro_x_radps",
    "gyro_y_radps",
    "gyro_z_radps",
    "imu_accel_x_mps2",
    "imu_accel_y_mps2",
    "imu_accel_z_mps2",
)


POSITION_COLUMNS = ("lat_deg", "lon_deg")


def write_drive_csv(
    path: str | Path,
    drive: Drive,
    layout: str = "full",
    fixes: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> None:
    """Write a simulated drive: every column ('full'), or only the 'imu' or 'body' layout's.

    ``fixes`` (time s, latitude deg, longitude deg) go on the rows nearest their times, in
    ``lat_deg, lon_deg`` columns (empty between fixes).
    """
    if layout not in LAYOUTS:
        raise ValueError(f"unknown layout {layout!r}; choose one of {', '.join(LAYOUTS)}")
    data = np.column_stack(
        [
            drive.time_s,
            drive.distance_m,
            drive.speed_mps,
            drive.q,
            drive.body_acc[:, 0],
            drive.body_acc[:, 1],
            drive.body_acc[:, 2],
            drive.gyro,
            drive.specific_force,
        ]
    )
    names = LAYOUTS[layout] or DRIVE_COLUMNS
    data = data[:, [DRIVE_COLUMNS.index(n) for n in names]]
    if fixes is not None:
        fix_t, lat, lon = (np.asarray(a, dtype=float) for a in fixes)
        rows = np.clip(
            np.searchsorted(drive.time_s, fix_t - 0.5 / drive.rate_hz), 0, len(drive) - 1
        )
        pos = np.full((len(drive), 2), np.nan)
        pos[rows, 0], pos[rows, 1] = lat, lon
        data = np.column_stack([data, pos])
        names = tuple(names) + POSITION_COLUMNS
    # Stamps of an irregular stream need more digits than the signals (ns over hours).
    fmt = ["%.12g" if n == "time_s" else "%.9g" for n in names]
    np.savetxt(path, data, delimiter=",", header=",".join(names), comments="", fmt=fmt)


@dataclass
class CsvTable:
    """Numeric columns of a CSV by name; ``line_of(i)`` gives the file line of data row i."""

    columns: dict[str, np.ndarray]
    path: Path

    def has(self, *names: str) -> bool:
        """Whether every named column is present."""
        return all(n in self.columns for n in names)

    def get(self, name: str) -> np.ndarray:
        """Return a column; a UserError naming the file and the columns when it is missing."""
        if name not in self.columns:
            raise UserError(
                f"{self.path}: missing column '{name}' (columns: {shown(self.columns)})"
            )
        return self.columns[name]


def read_numeric_csv(path: str | Path) -> CsvTable:
    """Read a CSV with a header row of names and numeric data; names the line of any bad value.

    Empty cells and ``nan`` read as NaN (callers decide how to treat gaps); text is an error.
    """
    file = Path(path)
    try:
        handle = file.open(newline="", encoding="utf-8-sig")  # -sig: a spreadsheet's BOM
    except OSError as exc:
        raise UserError(f"cannot read {file}: {exc.strerror or exc}") from None
    reader = csv.reader(handle)
    try:
        with handle:
            rows = _numeric_rows(file, reader)
    except (csv.Error, UnicodeDecodeError) as exc:
        raise UserError(
            f"{file}: line {reader.line_num + 1}: not a readable CSV line ({exc})"
        ) from None
    header, rows = rows[0], rows[1:]
    if not rows:
        raise UserError(f"{file}: no data rows")
    data = np.array(rows, dtype=float)
    return CsvTable(columns={name: data[:, j] for j, name in enumerate(header)}, path=file)


def peek_rate_hz(path: str | Path, rows: int = 64) -> float | None:
    """Nominal sample rate (Hz) of a drive CSV from the ``time_s`` of its first ``rows`` rows.

    None when that cannot be told (no such file or column, too few or non-numeric stamps): the
    full read reports what is wrong.
    """
    try:
        with Path(path).open(newline="", encoding="utf-8-sig") as handle:
            reader = csv.reader(handle)
            header = [h.strip() for h in next(reader)]
            column = header.index("time_s")
            stamps = []
            for row in reader:
                if len(stamps) >= rows:
                    break
                if len(row) == len(header) and row[column].strip():
                    stamps.append(float(row[column]))
    except (OSError, StopIteration, ValueError, csv.Error, UnicodeDecodeError):
        return None
    steps = np.diff(np.asarray(stamps))
    steps = steps[np.isfinite(steps) & (steps > 0)]
    return float(1.0 / np.median(steps)) if steps.size >= 2 else None


def _numeric_rows(file: Path, reader: Iterator[list[str]]) -> list:
    """Return the header (a list of names), then one list of floats per data row."""
    try:
        header = [h.strip() for h in next(reader)]
    except StopIteration:
        raise UserError(f"{file}: empty file") from None
    if len(set(header)) != len(header) or not all(header):
        raise UserError(f"{file}: line 1: header must hold unique, non-empty column names")
    rows: list = [header]
    for line_no, row in enumerate(reader, start=2):
        if not row or all(not cell.strip() for cell in row):
            continue
        if len(row) != len(header):
            raise UserError(
                f"{file}: line {line_no}: expected {len(header)} values, found {len(row)}"
            )
        try:
            rows.append([float(cell) if cell.strip() else np.nan for cell in row])
        except ValueError:
            bad = next(c for c in row if _not_number(c))
            raise UserError(f"{file}: line {line_no}: {bad!r} is not a number") from None
    return rows


def imu_columns(table: CsvTable) -> tuple[np.ndarray, np.ndarray]:
    """Sensor-frame specific force and gyro (n, 3 each) of an IMU-layout table; absent axes NaN.

    ``imu_accel_z_mps2`` falls back to ``accel_z_mps2`` (specific force with g) and
    ``gyro_y_radps`` is required; the other axes are optional.
    """
    if not table.has("gyro_y_radps"):
        table.get("gyro_y_radps")  # raises, naming the columns present
    n = table.get("time_s").size
    nan = np.full(n, np.nan)
    fz = table.columns.get("imu_accel_z_mps2", table.columns.get("accel_z_mps2"))
    if fz is None:
        table.get("imu_accel_z_mps2")
    force = np.column_stack(
        [
            table.columns.get("imu_accel_x_mps2", nan),
            table.columns.get("imu_accel_y_mps2", nan),
            fz,
        ]
    )
    gyro = np.column_stack([table.columns.get(c, nan) for c in IMU_GYRO_COLUMNS])
    return force, gyro


def _not_number(cell: str) -> bool:
    try:
        float(cell) if cell.strip() else None
        return False
    except ValueError:
        return True
