"""A recorded drive as the identifiers and the scoring need it: measurements, truth if known."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from road_id.errors import UserError
from road_id.io.drive_csv import CsvTable, imu_columns, read_numeric_csv
from road_id.model.vehicle import ImuPose
from road_id.signals import Measurements, from_body, from_imu


@dataclass
class Fixes:
    """GPS fixes of a drive: times (s, the measurements' clock), latitude and longitude (deg)."""

    time_s: np.ndarray
    lat_deg: np.ndarray
    lon_deg: np.ndarray


@dataclass
class DriveInput:
    """Measurements of a drive, with front-track truth at the same samples if the source has it."""

    measurements: Measurements
    # (n, 2) road heights under the front tyres (m): left, right
    truth_front: np.ndarray | None = None
    warnings: list[str] = field(default_factory=list)
    distance_offset_m: float = 0.0  # odometry distance of the first sample (bags), else 0
    fixes: Fixes | None = None  # GPS fixes (CSV lat_deg, lon_deg), when recorded


def drive_from_table(table: CsvTable, pose: ImuPose = ImuPose()) -> DriveInput:
    """Read a drive table: body layout with ``pitch_acc_radps2``, else IMU layout (drive_csv).

    ``pose`` is the IMU's lever arm and mounting rotation (the vehicle's ``imu`` section).
    """
    t = table.get("time_s")
    if not table.has("speed_mps"):
        raise UserError(
            f"{table.path}: missing column 'speed_mps' (the identifiers need the vehicle speed)"
        )
    speed = table.get("speed_mps")
    try:
        if table.has("pitch_acc_radps2"):
            roll = table.columns.get("roll_acc_radps2")
            m = from_body(t, speed, table.get("accel_z_mps2"), table.get("pitch_acc_radps2"), roll)
        elif table.has("gyro_y_radps"):
            force, gyro = imu_columns(table)
            m = from_imu(t, speed, force, gyro, pose=pose)
        else:
            raise UserError(
                "need either pitch_acc_radps2 (body layout) or gyro_y_radps (IMU layout)"
            )
    except UserError as exc:
        raise UserError(f"{table.path}: {exc}") from None
    drive = DriveInput(measurements=m, warnings=m.gaps.warnings())
    if table.has("q_fl_m", "q_fr_m"):
        # The truth on the measurement grid (the resampler's samples, not the file's stamps).
        stamped = np.isfinite(t)
        drive.truth_front = np.column_stack(
            [np.interp(m.time_s, t[stamped], table.get(c)[stamped]) for c in ("q_fl_m", "q_fr_m")]
        )
    if table.has("lat_deg", "lon_deg"):
        lat, lon = table.get("lat_deg"), table.get("lon_deg")
        ok = np.isfinite(lat) & np.isfinite(lon) & np.isfinite(t)
        drive.fixes = Fixes(t[ok], lat[ok], lon[ok])
    return drive


def read_drive_csv(path: str | Path, pose: ImuPose = ImuPose()) -> DriveInput:
    """Read a drive CSV file (body or IMU layout); ``pose`` places and turns its IMU."""
    return drive_from_table(read_numeric_csv(path), pose)
