"""Model-based road estimator: cost per input sample, against the exact simulator in the same run.

Prints the estimator's cost per 1 kHz input sample (offline ``estimate`` and streaming ``push`` in
0.1 s chunks, with and without roll), its real-time factor, the ratio to the simulator's cost for
the same record (the baseline) and its accuracy on that held-out road (0.5-30 m band), for both
filters: the exact time-stepped one (``steady_state=False``) and the default distance-stepped one
with steady-state gains, with the accuracy difference between them on the same drive. Then the
IMU layout (gyro rates and specific force, roll rate measured) at 100, 400 and 1000 Hz, the body
layout at 200 Hz (the fleet's drives: not decimated, filtered at its own rate), drives whose
speed varies (60-100 km/h with a 30 s period, and the evaluation's varying drive, 50-90 km/h at
up to 2 m/s^2, and a drift of 75-85 km/h at up to 0.1 m/s^2), the error of gain scheduling
(the steady state of the speed's scheduled bin, the acceleration criterion lifted) against the
exact filter at peak accelerations of 0.1-3 m/s^2, and 5 km drives at 1 kHz and 200 Hz (the
fixed cost of a record's start, where the filter runs time-varying until it reaches its steady
state, spread over more road).

``python -m benchmarks.bench_kalman varying`` (or ``imu``, ``200hz``, ``scheduling``, ``long``)
runs only those rows, each against the exact filter in the same run.
"""

from __future__ import annotations

import sys
import time
from dataclasses import replace

import numpy as np

import road_id.identification.kalman.drift as drift
from benchmarks._timing import best_time
from road_id.evaluation.cases import VARYING_DURATION_S, varying_speed_mps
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
LONG_M = 5000.0
SEED = 40001  # a road never used to choose the estimator's settings
EXACT = {"steady_state": False}


def _error(est: RoadEstimate, drive, track: str) -> float:
    grid, values = to_distance_grid(est.distance_m, getattr(est, f"{track}_m"), 0.05)
    left, right = drive.road.at(drive.road_offset_m + grid)
    truth = {"avg": 0.5 * (left + right), "left": left}[track]
    keep = slice(600, -600)
    result = score(bandpass_distance(values, 0.05)[keep], bandpass_distance(truth, 0.05)[keep])
    return result.relative_rms_error


def _run(vehicle, config: KalmanConfig, drive, channels, repeat: int = 1):
    """Return (seconds, estimate) of an offline estimate (best of ``repeat``)."""
    out = {}

    def call():
        out["est"] = KalmanRoadEstimator(vehicle, config).estimate(
            drive.time_s, drive.speed_mps, channels
        )

    return best_time(call, repeat=repeat, warmup=False), out["est"]


def _compare(label: str, vehicle, config: KalmanConfig, drive, channels, tracks=("avg",)):
    """Print the exact and the fast filter's real-time factors and errors on one drive."""
    duration = drive.time_s[-1]
    exact_s, exact = _run(vehicle, replace(config, **EXACT), drive, channels)
    fast_s, fast = _run(vehicle, config, drive, channels, repeat=2)
    errors = []
    for track in tracks:
        e0, e1 = _error(exact, drive, track), _error(fast, drive, track)
        errors.append(f"{track} {e0:.4f} -> {e1:.4f} ({e1 - e0:+.4f})")
    print(
        f"{label}: exact {duration / exact_s:6.1f}x real time, fast {duration / fast_s:6.1f}x "
        f"({exact_s / fast_s:4.1f} times faster); error exact -> fast: {', '.join(errors)}"
    )
    return fast_s


def main(sections: list[str] | None = None) -> None:
    """Print the estimator's costs and accuracy against the simulator baseline.

    ``sections``: only these of :data:`SECTIONS` (``python -m benchmarks.bench_kalman varying``);
    all by default.
    """
    vehicle = load_vehicle()
    if sections:
        unknown = sorted(set(sections) - set(SECTIONS))
        if unknown:
            raise SystemExit(f"unknown section(s) {unknown}; available: {sorted(SECTIONS)}")
        for name in sections:
            SECTIONS[name](vehicle)
        return
    u = SPEED_KMH / 3.6
    road = _held_out_road()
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
        for kind, extra in (("exact", EXACT), ("fast ", {})):
            config = KalmanConfig(use_roll=use_roll, **extra)
            label = f"{kind} {'roll   ' if use_roll else 'no roll'}"
            offline_s, est = _run(vehicle, config, drive, drive.body_acc)
            stream = KalmanRoadEstimator(vehicle, config)
            start = time.perf_counter()
            for i in range(0, n, 100):
                sl = slice(i, i + 100)
                stream.push(drive.time_s[sl], drive.speed_mps[sl], drive.body_acc[sl])
            stream.finish()
            stream_s = time.perf_counter() - start
            accuracy = f"axle average {_error(est, drive, 'avg'):.4f}"
            if use_roll:
                accuracy += f", front-left {_error(est, drive, 'left'):.4f}"
            for name, seconds in (("estimate", offline_s), ("push 0.1 s", stream_s)):
                print(
                    f"kalman {label} {name:10s}: {seconds / n * 1e6:7.2f} us/sample, "
                    f"{duration / seconds:6.1f}x real time, "
                    f"{seconds / simulator_s:6.1f}x the simulator"
                )
            print(f"kalman {label} accuracy (0.5-30 m band, relative RMS error): {accuracy}")
    print(
        f"({len(est)} estimates, one per {config.grid_dx_m} m; latency at {SPEED_KMH:.0f} km/h: "
        f"{KalmanRoadEstimator(vehicle).latency_s(u):.1f} s)"
    )
    print("exact (time-stepped) against fast (distance-stepped, steady-state gains), offline:")
    _compare(
        "body 1 kHz, roll    ",
        vehicle,
        KalmanConfig(use_roll=True),
        drive,
        drive.body_acc,
        ("avg", "left"),
    )
    imu_rates(vehicle, road)
    body_200hz(vehicle, road)
    varying_speed(vehicle)
    scheduling(vehicle)
    long_drive(vehicle)


def _held_out_road():
    """Return the held-out class C road of the 500 m records."""
    return make_profile(class_gd_n0("C"), LENGTH_M + 30.0, seed=SEED)


def imu_rates(vehicle, road) -> None:
    """Print the IMU layout's exact and fast filters at 100, 400 and 1000 Hz (same road)."""
    u = SPEED_KMH / 3.6
    config = KalmanConfig(use_roll=True, imu_position_m=(0.0, 0.0, 0.0))
    for rate in (100.0, 400.0, 1000.0):
        drive = simulate_drive(
            vehicle, road, u, duration_s=LENGTH_M / u, rate_hz=rate, noise=0.05, seed=SEED
        )
        channels = imu_input(drive.specific_force, drive.gyro, np.zeros(3))
        label = f"imu {rate:4.0f} Hz ({estimator_rate(rate, config):5.1f} Hz)"
        _compare(label, vehicle, config, drive, channels)
    print("  (at 100 Hz nothing is decimated: both runs are the time-stepped filter)")


def body_200hz(vehicle, road) -> None:
    """Print both filters on the body layout at 200 Hz, 80 and 50 km/h (same road)."""
    for kmh in (80.0, 50.0):
        u = kmh / 3.6
        drive = simulate_drive(
            vehicle, road, u, duration_s=LENGTH_M / u, rate_hz=200.0, noise=0.05, seed=SEED
        )
        _compare(f"body 200 Hz, {kmh:.0f} km/h", vehicle, KalmanConfig(), drive, drive.body_acc)


def varying_speed(vehicle) -> None:
    """Print both filters on drives whose speed varies (60-100 km/h; the evaluation's drive)."""
    length = 1500.0

    def speed(t):
        return (80.0 + 20.0 * np.sin(2.0 * np.pi * np.asarray(t) / 30.0)) / 3.6

    road = make_profile(class_gd_n0("C"), length + 30.0, seed=SEED + 1)
    drive = simulate_drive(
        vehicle, road, speed, duration_s=length / (80 / 3.6), noise=0.05, seed=SEED + 1
    )
    _compare("body 1 kHz, 60-100 km/h", vehicle, KalmanConfig(), drive, drive.body_acc)
    road = make_profile(class_gd_n0("C"), 1000.0, seed=SEED + 3)
    drive = simulate_drive(
        vehicle, road, varying_speed_mps, duration_s=VARYING_DURATION_S, noise=0.05, seed=SEED + 3
    )
    _compare("body 1 kHz, 50-90 km/h, 2 m/s^2", vehicle, KalmanConfig(), drive, drive.body_acc)
    drive = _cosine_drive(vehicle, 75.0, 85.0, 0.1, 40.0, SEED + 4)
    _compare("body 1 kHz, 75-85 km/h, 0.1 m/s^2", vehicle, KalmanConfig(), drive, drive.body_acc)


def _cosine_drive(vehicle, low_kmh, high_kmh, accel_mps2, duration_s, seed):
    """Simulate a drive whose speed is a cosine from ``low_kmh`` towards ``high_kmh``."""
    low, amplitude = low_kmh / 3.6, 0.5 * (high_kmh - low_kmh) / 3.6
    omega = accel_mps2 / amplitude

    def speed(t):
        return low + amplitude * (1.0 - np.cos(omega * np.asarray(t, dtype=float)))

    road = make_profile(class_gd_n0("C"), high_kmh / 3.6 * duration_s + 40.0, seed=seed)
    return simulate_drive(vehicle, road, speed, duration_s=duration_s, noise=0.05, seed=seed)


def scheduling(vehicle) -> None:
    """Print the error of gain scheduling against the exact filter, by peak acceleration.

    The fast filter with its acceleration criterion lifted (``MAX_SCHEDULED_ACCEL_MPS2``):
    on the steady state of the scheduled bin nearest to the speed wherever the measurement is
    complete, however fast the speed changes (50-90 km/h cosines, 30 s, one road each).
    """
    limit = drift.MAX_SCHEDULED_ACCEL_MPS2
    for i, accel in enumerate((0.1, 0.25, 0.5, 1.0, 2.0, 3.0)):
        drive = _cosine_drive(vehicle, 50.0, 90.0, accel, 30.0, SEED + 10 + i)
        drift.MAX_SCHEDULED_ACCEL_MPS2 = np.inf
        try:
            label = f"scheduled at any acceleration, peak {accel:4.2f} m/s^2"
            _compare(label, vehicle, KalmanConfig(), drive, drive.body_acc)
        finally:
            drift.MAX_SCHEDULED_ACCEL_MPS2 = limit


def long_drive(vehicle) -> None:
    """Print both filters on 5 km drives (the start's fixed cost spread over more road)."""
    u = SPEED_KMH / 3.6
    road = make_profile(class_gd_n0("C"), LONG_M + 30.0, seed=SEED + 2)
    for rate in (1000.0, 200.0):
        drive = simulate_drive(
            vehicle, road, u, duration_s=LONG_M / u, rate_hz=rate, noise=0.05, seed=SEED + 2
        )
        label = f"body {rate:4.0f} Hz, {LONG_M / 1000:.0f} km"
        _compare(label, vehicle, KalmanConfig(), drive, drive.body_acc)


def estimator_rate(rate_hz: float, config: KalmanConfig) -> float:
    """Return the internal rate the exact estimator picks for an input rate."""
    return rate_hz / max(1, int(round(rate_hz / config.rate_hz)))


SECTIONS = {
    "imu": lambda vehicle: imu_rates(vehicle, _held_out_road()),
    "200hz": lambda vehicle: body_200hz(vehicle, _held_out_road()),
    "varying": varying_speed,
    "scheduling": scheduling,
    "long": long_drive,
}


if __name__ == "__main__":
    main(sys.argv[1:])
