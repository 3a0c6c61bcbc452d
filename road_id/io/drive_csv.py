"""Drive CSV files: what ``road-id simulate`` writes and ``road-id identify`` reads.

Columns written by :func:`write_drive_csv` (SI units, REP 103 body axes):

``time_s, distance_m, speed_mps`` (front-axle distance, 0 at the first sample),
``q_fl_m, q_fr_m, q_rl_m, q_rr_m`` (road under each tyre, the ground truth),
``accel_z_mps2`` (body-centroid vertical acceleration z5'', gravity removed),
``roll_acc_radps2, pitch_acc_radps2`` (z6'', z7''), ``gyro_x_radps, gyro_y_radps, gyro_z_radps``,
``imu_accel_x_mps2, imu_accel_y_mps2, imu_accel_z_mps2`` (IMU specific force, +g on z when level),
and, for a drive along a route, ``lat_deg, lon_deg`` (WGS 84 GPS fixes; empty between fixes).

Two input layouts are accepted for identification (:func:`read_drive_csv`):

* body layout: ``time_s, speed_mps, accel_z_mps2, pitch_acc_radps2`` [, ``roll_acc_radps2``];
* IMU layout (no ``pitch_acc_radps2``): ``time_s, speed_mps, accel_z_mps2`` as specific force with g,
  ``gyro_y_radps`` [, ``gyro_x_radps``]; angular accelerations are derived from the rates.
"""
from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from road_id.errors import UserError
from road_id.model.simulation import Drive

DRIVE_COLUMNS = ("time_s", "distance_m", "speed_mps", "q_fl_m", "q_fr_m", "q_rl_m", "q_rr_m",
                 "accel_z_mps2", "roll_acc_radps2", "pitch_acc_radps2", "gyro_x_radps", "gyro_y_radps",
                 "gyro_z_radps", "imu_accel_x_mps2", "imu_accel_y_mps2", "imu_accel_z_mps2")


POSITION_COLUMNS = ("lat_deg", "lon_deg")


def write_drive_csv(path: str | Path, drive: Drive,
                    fixes: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None) -> None:
    """Write a simulated drive (see module docstring for the columns).

    ``fixes`` (time s, latitude deg, longitude deg) go on the rows nearest their times.
    """
    data = np.column_stack([drive.time_s, drive.distance_m, drive.speed_mps, drive.q,
                            drive.body_acc[:, 0], drive.body_acc[:, 1], drive.body_acc[:, 2],
                            drive.gyro, drive.specific_force])
    columns = DRIVE_COLUMNS
    if fixes is not None:
        fix_t, lat, lon = (np.asarray(a, dtype=float) for a in fixes)
        rows = np.clip(np.searchsorted(drive.time_s, fix_t - 0.5 / drive.rate_hz), 0,
                       len(drive) - 1)
        pos = np.full((len(drive), 2), np.nan)
        pos[rows, 0], pos[rows, 1] = lat, lon
        data = np.column_stack([data, pos])
        columns = DRIVE_COLUMNS + POSITION_COLUMNS
    np.savetxt(path, data, delimiter=",", header=",".join(columns), comments="", fmt="%.9g")


@dataclass
class CsvTable:
    """Numeric columns of a CSV by name; ``line_of(i)`` gives the file line of data row i."""

    columns: dict[str, np.ndarray]
    path: Path

    def has(self, *names: str) -> bool:
        return all(n in self.columns for n in names)

    def get(self, name: str) -> np.ndarray:
        if name not in self.columns:
            raise UserError(f"{self.path}: missing column '{name}' (columns: {', '.join(self.columns)})")
        return self.columns[name]


def read_numeric_csv(path: str | Path) -> CsvTable:
    """Read a CSV with a header row of names and numeric data; names the line of any bad value.

    Empty cells and ``nan`` read as NaN (callers decide how to treat gaps); text is an error.
    """
    file = Path(path)
    try:
        handle = file.open(newline="")
    except OSError as exc:
        raise UserError(f"cannot read {file}: {exc.strerror or exc}") from None
    with handle:
        reader = csv.reader(handle)
        try:
            header = [h.strip() for h in next(reader)]
        except StopIteration:
            raise UserError(f"{file}: empty file") from None
        if len(set(header)) != len(header) or not all(header):
            raise UserError(f"{file}: line 1: header must hold unique, non-empty column names")
        rows: list[list[float]] = []
        for line_no, row in enumerate(reader, start=2):
            if not row or all(not cell.strip() for cell in row):
                continue
            if len(row) != len(header):
                raise UserError(f"{file}: line {line_no}: expected {len(header)} values, found {len(row)}")
            try:
                rows.append([float(cell) if cell.strip() else np.nan for cell in row])
            except ValueError:
                bad = next(c for c in row if _not_number(c))
                raise UserError(f"{file}: line {line_no}: {bad!r} is not a number") from None
    if not rows:
        raise UserError(f"{file}: no data rows")
    data = np.array(rows, dtype=float)
    return CsvTable(columns={name: data[:, j] for j, name in enumerate(header)}, path=file)


def _not_number(cell: str) -> bool:
    try:
        float(cell) if cell.strip() else None
        return False
    except ValueError:
        return True
