"""Choosing what a command reads: a drive CSV or a bag, and identifying it (scored if possible)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from road_id.evaluation.metrics import Score
from road_id.evaluation.truth import score_against_truth
from road_id.fleet.positions import Positions, drive_positions
from road_id.identification.identify import build_identifier, gap_warnings, identify_measurements
from road_id.identification.profile import DEFAULT_OUTPUT_DX_M, ProfileEstimate
from road_id.io.bag_drive import drive_from_bag
from road_id.io.drives import DriveInput, read_drive_csv
from road_id.model.route import Route
from road_id.model.vehicle import ImuPose, Vehicle
from road_id.series import trapezoid_distance


def load_drive(path: str | Path, pose: ImuPose = ImuPose()) -> DriveInput:
    """Read a drive from a drive CSV file or a rosbag2 directory; ``pose`` places its IMU."""
    p = Path(path)
    return drive_from_bag(p, pose) if p.is_dir() else read_drive_csv(p, pose)


@dataclass
class IdentifyResult:
    """An identified drive: the estimate, and its band-limited truth and scores when known."""

    estimate: ProfileEstimate
    band_m: tuple[float, float]
    # (len(estimate), 3) band-limited truth at the estimate's points
    truth: np.ndarray | None = None
    scores: dict[str, Score] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    distance_offset_m: float = 0.0  # add to estimate.distance_m for the odom frame (bags)
    # where the drive's GPS fixes place each estimate point (NaN where they do not), or None
    positions: Positions | None = None


def identify_file(
    path: str | Path,
    vehicle: Vehicle,
    *,
    model_path: str | Path | None = None,
    method: str | None = None,
    use_roll: bool | None = None,
    dx_m: float = DEFAULT_OUTPUT_DX_M,
    progress: Callable[[str], None] | None = None,
    route: Route | None = None,
) -> IdentifyResult:
    """Load a drive, identify it, and score it when it carries its true road.

    A drive with GPS fixes gets the position of every estimate point
    (:func:`road_id.fleet.positions.drive_positions`: snapped onto ``route`` if given).
    """
    drive = load_drive(path, vehicle.imu_pose)
    m = drive.measurements
    identifier = build_identifier(
        vehicle,
        method=method,
        model_path=model_path,
        use_roll=use_roll,
        progress=progress,
        source="imu" if m.imu is not None else "body",
        input_rate_hz=m.input_rate_hz,
    )
    est = identify_measurements(identifier, m, dx_m)
    result = IdentifyResult(
        estimate=est,
        band_m=identifier.band_m,
        warnings=drive.warnings + gap_warnings(m, est),
        distance_offset_m=drive.distance_offset_m,
    )
    if drive.fixes is not None and drive.fixes.time_s.size >= 2 and len(est):
        odometry = trapezoid_distance(m.time_s, m.speed_mps)  # the estimate's distance frame
        f = drive.fixes
        result.positions = drive_positions(
            f.time_s, f.lat_deg, f.lon_deg, m.time_s, odometry, est.distance_m, route=route
        )
        missing = int(np.count_nonzero(~result.positions.placed))
        if missing:
            result.warnings.append(
                f"GPS fixes do not cover {missing} of {len(est)} profile points "
                "(outages, or before the first / after the last fix): no position there"
            )
    elif route is not None:
        result.warnings.append("the drive has no GPS fixes: no position on the route")
    if drive.truth_front is not None:
        result.truth, result.scores = score_against_truth(
            est, m, drive.truth_front, identifier.band_m
        )
    return result
