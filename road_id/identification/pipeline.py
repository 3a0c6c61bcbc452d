"""Offline identification of a recorded drive, whatever it is stored in (CSV or bag).

``input -> Measurements -> identifier -> ProfileEstimate (+ scores when the input holds truth)``.
The learned identifiers estimate the band-limited profile directly; the model-based smoother
estimates the raw elevation, which is band-limited here on the same distance grid.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from road_id.io.drive_csv import CsvTable, read_numeric_csv
from road_id.errors import UserError
from road_id.identification.identify import DEFAULT_OUTPUT_DX_M, ProfileEstimate, band_limit_raw, identify
from road_id.evaluation.metrics import Score
from road_id.evaluation.scoring import score_estimate, truth_on_estimate
from road_id.identification.targets import DEFAULT_BAND_M
from road_id.signals import Measurements, from_body, from_imu
from road_id.model.vehicle import Vehicle


@dataclass
class DriveInput:
    """Measurements of a drive, with front-track truth at the same samples when the source has it."""

    measurements: Measurements
    truth_front: np.ndarray | None = None   # (n, 2) left, right road heights under the front tyres (m)
    warnings: list[str] = field(default_factory=list)
    distance_offset_m: float = 0.0          # odometry distance of the first sample (bags), else 0


@dataclass
class IdentifyResult:
    estimate: ProfileEstimate
    band_m: tuple[float, float]
    truth: np.ndarray | None = None         # (len(estimate), 3) band-limited truth at the estimate's points
    scores: dict[str, Score] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    distance_offset_m: float = 0.0   # add to estimate.distance_m for the odom frame (bags)


def measurements_from_table(table: CsvTable) -> DriveInput:
    """Body layout when ``pitch_acc_radps2`` is present, otherwise the IMU layout (see road_id.io.drive_csv)."""
    t = table.get("time_s")
    if table.has("speed_mps"):
        speed = table.get("speed_mps")
    else:
        raise UserError(f"{table.path}: missing column 'speed_mps' (the identifiers need the vehicle speed)")
    if table.has("pitch_acc_radps2"):
        roll = table.columns.get("roll_acc_radps2")
        m = from_body(t, speed, table.get("accel_z_mps2"), table.get("pitch_acc_radps2"), roll)
    elif table.has("gyro_y_radps"):
        fz = table.columns.get("imu_accel_z_mps2", table.get("accel_z_mps2"))
        m = from_imu(t, speed, fz, table.get("gyro_y_radps"), table.columns.get("gyro_x_radps"))
    else:
        raise UserError(f"{table.path}: need either pitch_acc_radps2 (body layout) or gyro_y_radps (IMU layout)")
    drive = DriveInput(measurements=m)
    if table.has("q_fl_m", "q_fr_m"):
        drive.truth_front = np.column_stack([table.get("q_fl_m"), table.get("q_fr_m")])
    return drive


def load_drive(path: str | Path) -> DriveInput:
    """A drive CSV file or a rosbag2 directory."""
    p = Path(path)
    if p.is_dir():
        from road_id.io.bag_drive import drive_from_bag

        return drive_from_bag(p)
    return measurements_from_table(read_numeric_csv(p))


def _gap_warnings(m: Measurements, est: ProfileEstimate) -> list[str]:
    out = []
    bad = int(np.sum(~m.valid))
    if bad:
        out.append(f"{bad} input sample(s) were NaN/Inf or otherwise invalid and were masked")
    for a, b in est.gaps:
        out.append(f"no estimate from {a:.1f} m to {b:.1f} m (invalid input or standstill)")
    if est.out_of_distribution_fraction > 0.01:
        out.append(f"{100 * est.out_of_distribution_fraction:.1f} % of the estimate lies outside the training "
                   "data (speed or signal level); treat it with care")
    return out


def kalman_profile(vehicle: Vehicle, m: Measurements, use_roll: bool, band_m: tuple[float, float],
                   dx_m: float = DEFAULT_OUTPUT_DX_M) -> ProfileEstimate:
    """The model-based smoother's raw estimate, band-limited on a uniform distance grid.

    With the IMU's own channels (``m.imu``) the smoother measures them at the IMU's lever arm
    (gyro rates as measured, the roll rate whenever the IMU has one: off the centre line the
    vertical channel holds roll too); otherwise the body-centroid accelerations. Without
    ``use_roll`` only the axle average is published. Points the smoother flags ``missing``
    (no measurement while the axle passed) are left out.
    """
    from road_id.identification.kalman import estimate_road

    raw = estimate_road(vehicle, m, use_roll)
    return band_limit_raw(raw, band_m, dx_m, use_roll)


def identify_measurements(vehicle: Vehicle, m: Measurements, *, model_path: str | Path | None = None,
                          method: str | None = None, use_roll: bool | None = None,
                          dx_m: float = DEFAULT_OUTPUT_DX_M,
                          progress: Callable[[str], None] | None = None) -> tuple[ProfileEstimate, tuple[float, float]]:
    """Run the chosen identifier; ``use_roll=None`` means the model's choice (the default model: no roll)."""
    roll = bool(use_roll)
    if roll and not m.has_roll:
        raise UserError("--roll needs roll in the input (roll_acc_radps2 or gyro_x_radps)")
    if method == "kalman":
        return kalman_profile(vehicle, m, roll, DEFAULT_BAND_M, dx_m), DEFAULT_BAND_M
    from road_id.identification.defaults import default_model
    from road_id.identification.model_file import load_model

    if model_path is not None:
        model = load_model(model_path, vehicle)
        if use_roll is None:
            roll = model.config.use_roll
        if model.config.use_roll and not m.has_roll:
            raise UserError(f"{model_path} uses roll; the input has no roll_acc_radps2 or gyro_x_radps")
        if method is not None and method != model.method:
            raise UserError(f"--method {method} does not match the model's method {model.method}")
    else:
        model = default_model(vehicle, method or "grnn", roll, progress=progress)
    if not model.config.use_roll and m.has_roll:
        m = Measurements(m.time_s, m.speed_mps, m.body_acc, False, m.valid)
    return identify(model, m, dx_m), model.spec.band_m


def identify_input(path: str | Path, vehicle: Vehicle, *, model_path: str | Path | None = None,
                   method: str | None = None, use_roll: bool | None = None, dx_m: float = DEFAULT_OUTPUT_DX_M,
                   progress_bar: Callable | None = None) -> IdentifyResult:
    """Identify a drive file; scores it when the file carries ground truth."""
    drive = load_drive(path)
    progress = None
    bar = None
    if progress_bar is not None:
        bar = progress_bar(0, "training the default model (first use)", "steps")
        progress = lambda msg: (bar.update(1), bar.set_postfix_str(msg))  # noqa: E731
    try:
        est, band = identify_measurements(vehicle, drive.measurements, model_path=model_path, method=method,
                                          use_roll=use_roll, dx_m=dx_m, progress=progress)
    finally:
        if bar is not None:
            bar.close()
    if len(est) == 0:
        raise UserError("no valid estimate: the drive is too short for the identifier's window or has no valid data")
    result = IdentifyResult(estimate=est, band_m=band, warnings=drive.warnings + _gap_warnings(drive.measurements, est),
                            distance_offset_m=drive.distance_offset_m)
    if drive.truth_front is not None:
        from road_id.identification.dataset import front_axle_distance

        m = drive.measurements
        dist = front_axle_distance(m.time_s, m.speed_mps)
        result.truth = truth_on_estimate(est, dist, drive.truth_front, band)
        try:
            result.scores = score_estimate(est, dist, drive.truth_front, band)
        except ValueError:
            result.scores = {}
        if not est.tracks_separable:
            result.scores = {"avg": result.scores["avg"]} if "avg" in result.scores else {}
    return result


def write_estimate_csv(path: str | Path, result: IdentifyResult) -> None:
    """Columns ``distance_m, time_s, left_m, right_m, avg_m, sigma_left_m, sigma_right_m, sigma_avg_m``
    and, when truth is known, ``truth_left_m, truth_right_m, truth_avg_m`` (band-limited like the estimate)."""
    est = result.estimate
    names = ["distance_m", "time_s", "left_m", "right_m", "avg_m", "sigma_left_m", "sigma_right_m", "sigma_avg_m"]
    cols = [est.distance_m, est.time_s, est.left_m, est.right_m, est.avg_m, est.sigma_left_m, est.sigma_right_m,
            est.sigma_avg_m]
    if result.truth is not None:
        names += ["truth_left_m", "truth_right_m", "truth_avg_m"]
        cols += [result.truth[:, 0], result.truth[:, 1], result.truth[:, 2]]
    np.savetxt(path, np.column_stack(cols), delimiter=",", header=",".join(names), comments="", fmt="%.9g")
