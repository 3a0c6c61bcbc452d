"""Model-based road estimator: cost per input sample, against the exact simulator in the same run.

Prints the estimator's cost per 1 kHz input sample (offline ``estimate`` and streaming ``push`` in
0.1 s chunks, with and without roll), its real-time factor, the ratio to the simulator's cost for
the same record (the baseline) and its accuracy on that held-out road (0.5-30 m band). Then the
IMU layout (gyro rates and specific force, roll rate measured) at 100, 400 and 1000 Hz: cost per
input sample and per second of data, as ratios to the same baseline.
"""

from __future__ import annotations

import time

import numpy as np

from road_id.evaluation.metrics import score
from road_id.identification.kalman import (
    KalmanConfig,
    KalmanRoadEstimator,
    RoadEstimate,
    imu_input,
)
from road_id.identification.targets import bandpass_distance, to_distance_grid
from road_id.model.iso8608 import class_gd_n0
from road_id.model.road import make_profile
from road_id.model.simulation import simulate_drive
from road_id.model.vehicle import load_vehicle

SPEED_KMH = 80.0
LENGTH_M = 500.0
SEED = 40001  # a road never used to choose the estimator's settings


def _error(est: RoadEstimate, drive, track: str) -> float:
    grid, values = to_distance_grid(est.distance_m, getattr(est, f"{track}_m"), 0.05)
    left, right = drive.road.at(drive.road_offset_m + grid)
    truth = {"avg": 0.5 * (left + right), "left": left}[track]
    keep = slice(600, -600)
    result = score(bandpass_distance(values, 0.05)[keep], bandpass_distance(truth, 0.05)[keep])
    return result.relative_rms_error


def main() -> None:
    """Print the estimator's costs and accuracy against the simulator baseline."""
    vehicle = load_vehicle()
    u = SPEED_KMH / 3.6
    road = make_profile(class_gd_n0("C"), LENGTH_M + 30.0, seed=SEED)
    start = time.perf_counter()
    drive = simulate_drive(vehicle, road, u, duration_s=LENGTH_M / u, noise=0.05, seed=SEED)
    simulator_s = time.perf_counter() - start
    n = len(drive)
    duration = drive.time_s[-1]
    print(
        f"record: {LENGTH_M:.0f} m at {SPEED_KMH:.0f} km/h, class C, 5 % noise, {n} samples "
        "at 1 kHz"
    )
    print(f"baseline  exact simulator: {simulator_s / n * 1e6:7.2f} us/sample")
    for use_roll in (False, True):
        config = KalmanConfig(use_roll=use_roll)
        label = "roll   " if use_roll else "no roll"
        start = time.perf_counter()
        est = KalmanRoadEstimator(vehicle, config).estimate(
            drive.time_s, drive.speed_mps, drive.body_acc
        )
        offline_s = time.perf_counter() - start
        stream = KalmanRoadEstimator(vehicle, config)
        chunk = 100
        start = time.perf_counter()
        for i in range(0, n, chunk):
            sl = slice(i, i + chunk)
            stream.push(drive.time_s[sl], drive.speed_mps[sl], drive.body_acc[sl])
        stream.finish()
        stream_s = time.perf_counter() - start
        accuracy = f"axle average {_error(est, drive, 'avg'):.4f}"
        if use_roll:
            accuracy += f", front-left {_error(est, drive, 'left'):.4f}"
        for name, seconds in (("estimate", offline_s), ("push 0.1 s", stream_s)):
            print(
                f"kalman {label} {name:10s}: {seconds / n * 1e6:7.2f} us/sample, "
                f"{duration / seconds:5.1f}x real time, "
                f"{seconds / simulator_s:6.1f}x the simulator"
            )
        print(f"kalman {label} accuracy (0.5-30 m band, relative RMS error): {accuracy}")
    print(
        f"({len(est)} estimates, one per {config.grid_dx_m} m; latency at {SPEED_KMH:.0f} km/h: "
        f"{KalmanRoadEstimator(vehicle).latency_s(u):.1f} s)"
    )
    baseline_us = simulator_s / n * 1e6
    imu_rates(vehicle, road, baseline_us)


def imu_rates(vehicle, road, baseline_us: float) -> None:
    """Print the IMU layout's cost per input sample at 100, 400 and 1000 Hz (same road)."""
    u = SPEED_KMH / 3.6
    config = KalmanConfig(use_roll=True, imu_position_m=(0.0, 0.0, 0.0))
    print("IMU layout (roll rate measured), offline estimate:")
    for rate in (100.0, 400.0, 1000.0):
        drive = simulate_drive(
            vehicle, road, u, duration_s=LENGTH_M / u, rate_hz=rate, noise=0.05, seed=SEED
        )
        channels = imu_input(drive.specific_force, drive.gyro, np.zeros(3))
        estimator = KalmanRoadEstimator(vehicle, config)
        start = time.perf_counter()
        estimator.estimate(drive.time_s, drive.speed_mps, channels)
        seconds = time.perf_counter() - start
        per_sample = seconds / len(drive) * 1e6
        print(
            f"kalman imu {rate:6.0f} Hz (internal {estimator_rate(rate, config):5.1f} Hz): "
            f"{per_sample:7.2f} us/sample = {per_sample / baseline_us:6.1f}x the simulator's "
            f"1 kHz sample, {drive.time_s[-1] / seconds:5.1f}x real time"
        )


def estimator_rate(rate_hz: float, config: KalmanConfig) -> float:
    """Return the internal rate the estimator picks for an input rate."""
    return rate_hz / max(1, int(round(rate_hz / config.rate_hz)))


if __name__ == "__main__":
    main()
