"""A recorded drive from a rosbag2 directory, as the offline identifiers and reports need it.

Reads ``imu/data_raw`` (sensor_msgs/Imu, preferred) or ``body/accel`` (geometry_msgs/AccelStamped),
``odom`` (speed and distance) and, when recorded, ``road/truth`` (the simulator's true profile),
``road/profile`` (what the live identifier published) and ``fix`` (sensor_msgs/NavSatFix GPS).
Times are the messages' header stamps.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from msg_adapters import (
    accel_batch_from_msgs,
    cloud_to_profile,
    imu_batch_from_msgs,
    odometry_from_msg,
)
from road_id.errors import UserError
from road_id.identification.dataset import TRUTH_GRID_DX_M
from road_id.identification.targets import DEFAULT_BAND_M, bandpass_distance, to_distance_grid
from road_id.io.bags import bag_info, read_topic_arrays
from road_id.io.drives import DriveInput, Fixes
from road_id.model.vehicle import ImuPose
from road_id.signals import from_body, from_imu

IMU_TOPIC, ACCEL_TOPIC, ODOM_TOPIC = "/imu/data_raw", "/body/accel", "/odom"
TRUTH_TOPIC, PROFILE_TOPIC = "/road/truth", "/road/profile"
FIX_TOPIC = "/fix"


@dataclass
class BagProfile:
    """A profile topic concatenated: distance (m, along odom x), left, right (m), sigma (m)."""

    distance_m: np.ndarray
    left_m: np.ndarray
    right_m: np.ndarray
    sigma_left_m: np.ndarray
    sigma_right_m: np.ndarray
    stamps_ns: np.ndarray  # per point: the message's header stamp


def read_profile_topic(bag_dir: str | Path, topic: str) -> BagProfile | None:
    """Read every PointCloud2 profile message of ``topic``, in distance order (None if absent)."""
    topics = {t.name for t in bag_info(bag_dir).topics}
    if topic not in topics:
        return None
    parts = [cloud_to_profile(msg) for _, msg in read_topic_arrays(bag_dir, topic)]
    if not parts:
        return None
    cat = lambda name: np.concatenate([np.asarray(getattr(p, name), dtype=float) for p in parts])  # noqa: E731
    stamps = np.concatenate([np.full(len(p.distance_m), p.stamp_ns) for p in parts])
    d = cat("distance_m")
    order = np.argsort(d, kind="stable")
    d = d[order]
    keep = np.concatenate([[True], np.diff(d) > 0])
    pick = lambda a: a[order][keep]  # noqa: E731
    return BagProfile(
        distance_m=d[keep],
        left_m=pick(cat("left_m")),
        right_m=pick(cat("right_m")),
        sigma_left_m=pick(cat("sigma_left")),
        sigma_right_m=pick(cat("sigma_right")),
        stamps_ns=pick(stamps),
    )


def _odometry(bag_dir: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    msgs = [odometry_from_msg(m) for _, m in read_topic_arrays(bag_dir, ODOM_TOPIC)]
    if not msgs:
        raise UserError(
            f"{bag_dir}: no {ODOM_TOPIC} messages; the identifiers need the vehicle speed"
        )
    t = np.array([o.stamp_ns for o in msgs], dtype=float) * 1e-9
    return t, np.array([o.speed_mps for o in msgs]), np.array([o.distance_m for o in msgs])


def drive_from_bag(bag_dir: str | Path, pose: ImuPose = ImuPose()) -> DriveInput:
    """Measurements (and truth when recorded) of a bagged drive; ``pose``: where its IMU sits."""
    bag_dir = Path(bag_dir)
    topics = {t.name for t in bag_info(bag_dir).topics}
    warnings: list[str] = []
    if IMU_TOPIC in topics:
        b = imu_batch_from_msgs([m for _, m in read_topic_arrays(bag_dir, IMU_TOPIC)])
        t = b["stamp_ns"] * 1e-9
        force, gyro, valid = b["specific_force"], b["gyro"], b["valid"]
        force = np.where(valid[:, None], force, np.nan)
        gyro = np.where(valid[:, None], gyro, np.nan)
        source = "imu"
    elif ACCEL_TOPIC in topics:
        b = accel_batch_from_msgs([m for _, m in read_topic_arrays(bag_dir, ACCEL_TOPIC)])
        t = b["stamp_ns"] * 1e-9
        lin = np.where(b["valid"][:, None], b["linear"], np.nan)
        ang = np.where(b["valid"][:, None], b["angular"], np.nan)
        source = "accel"
    else:
        raise UserError(f"{bag_dir}: neither {IMU_TOPIC} nor {ACCEL_TOPIC} was recorded")
    if t.size < 2:
        raise UserError(f"{bag_dir}: fewer than two {source} samples")
    order = np.argsort(t, kind="stable")
    t = t[order]
    dup = np.concatenate([[False], np.diff(t) <= 0])
    if dup.any():
        warnings.append(
            f"{int(dup.sum())} {source} message(s) with repeated or out-of-order stamps dropped"
        )
    keep = ~dup
    t = t[keep]
    odo_t, odo_u, odo_d = _odometry(bag_dir)
    speed = np.interp(t, odo_t, odo_u)
    if source == "imu":
        force, gyro = force[order][keep], gyro[order][keep]
        m = from_imu(t, speed, force, gyro, pose=pose)
    else:
        lin, ang = lin[order][keep], ang[order][keep]
        m = from_body(t, speed, lin[:, 2], ang[:, 1], ang[:, 0])
    warnings += m.gaps.warnings(source)
    drive = DriveInput(
        measurements=m, warnings=warnings, distance_offset_m=float(np.interp(t[0], odo_t, odo_d))
    )
    truth = read_profile_topic(bag_dir, TRUTH_TOPIC)
    if truth is not None:
        at = np.interp(m.time_s, odo_t, odo_d)  # the simulator's distance of each grid sample
        inside = (at >= truth.distance_m[0]) & (at <= truth.distance_m[-1])
        if inside.mean() > 0.9:
            drive.truth_front = np.column_stack(
                [
                    np.interp(at, truth.distance_m, truth.left_m),
                    np.interp(at, truth.distance_m, truth.right_m),
                ]
            )
        else:
            warnings.append(
                f"{TRUTH_TOPIC} covers only {100 * inside.mean():.0f} % of the drive; not scored"
            )
    if FIX_TOPIC in topics:
        from msg_adapters.navsatfix import fixes_from_msgs

        fixes = fixes_from_msgs([m for _, m in read_topic_arrays(bag_dir, FIX_TOPIC)])
        if len(fixes):
            drive.fixes = Fixes(fixes.stamp_ns * 1e-9, fixes.lat_deg, fixes.lon_deg)
    return drive


def truth_on_grid(truth: BagProfile) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Lay a recorded true profile on the uniform scoring grid.

    Returns (grid m, raw tracks (n, 2), band-limited tracks (n, 2)).
    """
    grid, tracks = to_distance_grid(
        truth.distance_m, np.column_stack([truth.left_m, truth.right_m]), TRUTH_GRID_DX_M
    )
    return grid, tracks, bandpass_distance(tracks, TRUTH_GRID_DX_M, DEFAULT_BAND_M)


__all__ = ["BagProfile", "drive_from_bag", "read_profile_topic", "truth_on_grid"]
