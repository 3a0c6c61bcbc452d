"""``road-id calibrate``: fit the car (payload, dampers, springs, tyres) to a drive."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from road_id.calibration import Calibration, NotConverged, calibrate
from road_id.calibration.parameters import DEFAULT_GROUPS, GROUPS, field_value
from road_id.calibration.vehicle_yaml import read_tree, write_fitted_yaml
from road_id.cli.common import add_vehicle, output_path, vehicle_arg, warn
from road_id.cli.inputs import load_drive
from road_id.errors import UserError
from road_id.io.drive_csv import read_numeric_csv
from road_id.model.iso8608 import classify_gd_n0
from road_id.model.vehicle import Vehicle
from road_id.signals import ImuChannels, Measurements


def add_params(p: argparse.ArgumentParser) -> None:
    """Add the ``--params`` option."""
    p.add_argument(
        "--params",
        default=",".join(DEFAULT_GROUPS),
        help=f"what to estimate, comma-separated from {','.join(GROUPS)} "
        f"(default: {','.join(DEFAULT_GROUPS)})",
    )


def add(sub: argparse._SubParsersAction) -> None:
    """Register ``road-id calibrate``."""
    p = sub.add_parser(
        "calibrate",
        help="fit the car's mass, dampers and tyres to a drive",
        description="Estimate the sprung mass (inertias in proportion), the damper "
        "and spring rates per axle and the tyre stiffness from a "
        "drive's body or IMU signals and speed alone, on an unknown "
        "road; write the fitted vehicle YAML (docs/calibration.md).",
    )
    p.add_argument("input", help="drive CSV or rosbag2 directory")
    add_vehicle(p)
    add_params(p)
    p.add_argument(
        "--no-roll",
        dest="roll",
        action="store_false",
        help="ignore the roll channel even when the drive has one",
    )
    p.add_argument("--out", required=True, help="fitted vehicle YAML")
    p.set_defaults(handler=run)


def drive_measurements(path: str, use_roll: bool, vehicle: Vehicle) -> Measurements:
    """Return a drive's measurements, without roll when asked.

    An IMU-layout drive CSV also brings its IMU channels (specific force, gyro rates, and the
    vehicle file's IMU position), so the fit uses the rates as measured instead of their
    smoothed derivative (docs/calibration.md section 2). Readers that attach the IMU channels
    themselves take precedence; they convert the IMU at the vehicle file's pose, as identify does.
    """
    m = load_drive(path, vehicle.imu_pose).measurements
    if m.imu is None and not Path(path).is_dir():
        table = read_numeric_csv(path)
        if not table.has("pitch_acc_radps2") and table.has("gyro_y_radps"):
            n = len(m)
            fz = table.columns.get("imu_accel_z_mps2", table.get("accel_z_mps2"))
            gx = table.columns.get("gyro_x_radps", np.full(n, np.nan))
            force = np.column_stack([np.full(n, np.nan), np.full(n, np.nan), fz])
            gyro = np.column_stack([gx, table.get("gyro_y_radps"), np.full(n, np.nan)])
            m.imu = ImuChannels(force, gyro, np.asarray(vehicle.imu_position_m, dtype=float))
    if not use_roll and m.has_roll:
        m = Measurements(m.time_s, m.speed_mps, m.body_acc, False, m.valid, m.imu)
    return m


def summary(cal: Calibration) -> list[str]:
    """Return the estimates, their 95 % intervals and change from the book, one line each."""
    lines = [
        f"calibrated {cal.book.name} on {cal.distance_m:.0f} m ({cal.n_segments} segments; "
        f"channels {', '.join(cal.channels)}; {cal.iterations} iterations)"
    ]
    for e in cal.estimates:
        path = e.parameter.yaml_paths[0]
        book = field_value(cal.book, path)
        lines.append(
            f"  {e.parameter.label:38s} x{e.scale:.3f} [{e.low:.3f}, {e.high:.3f}] "
            f"{e.change_pct:+6.1f} %  ({path} {book:g} -> {book * e.scale:.6g})"
        )
    lo, hi = cal.gd_interval_95
    lines.append(
        f"  {'road level Gd(n0)':38s} {cal.gd_n0_m3 * 1e6:.1f}e-6 m^3 "
        f"[{lo * 1e6:.1f}e-6, {hi * 1e6:.1f}e-6] (ISO 8608 class "
        f"{classify_gd_n0(cal.gd_n0_m3)})"
    )
    for c in cal.unidentified:
        lines.append(f"  not separable by this drive (book kept along it): {c.describe()}")
    return lines


def calibrate_drive(
    path: str, vehicle: Vehicle, params: str, use_roll: bool = True
) -> Calibration:
    """Calibrate ``vehicle`` on the drive at ``path`` (raises CalibrationError, NotConverged)."""
    groups = tuple(g.strip() for g in params.split(",") if g.strip())
    return calibrate(vehicle, drive_measurements(path, use_roll, vehicle), groups)


def calibrated_vehicle(path: str, book: Vehicle, has_model_file: bool) -> Vehicle:
    """``identify --calibrate``: the car fitted to the drive, the book car if the fit fails."""
    if has_model_file:
        raise UserError(
            "--calibrate cannot use --model: a model file belongs to the book car; "
            "the default model is trained for the fitted car instead"
        )
    try:
        cal = calibrate_drive(path, book, ",".join(DEFAULT_GROUPS))
    except NotConverged as exc:
        warn("identify", [f"calibration: {exc}"])
        return book
    for line in summary(cal):
        print(line)
    if cal.book_consistent:
        print("the book car lies inside every 95 % interval: identifying on the book car")
    return cal.car_to_use


def run(args: argparse.Namespace) -> int:
    """Calibrate, write the fitted file, print the estimates (exit 1 when not converged)."""
    out = output_path(args.out)
    book = vehicle_arg(args.vehicle)
    tree = read_tree(args.vehicle)
    try:
        cal = calibrate_drive(args.input, book, args.params, args.roll)
    except NotConverged as exc:
        print(f"road-id calibrate: {exc}; nothing written", file=sys.stderr)
        return 1
    write_fitted_yaml(out, tree, cal, args.input)
    for line in summary(cal):
        print(line)
    print(f"-> {out}")
    return 0
