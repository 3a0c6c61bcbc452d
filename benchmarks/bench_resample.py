"""Resampling and IMU conversion: cost per input sample at 100, 400 and 1000 Hz.

A 60 s IMU stream of the micro car at 80 km/h on a class-C road (3 % noise), once uniform and once
with 0.2 ms stamp jitter and 1 % dropped samples, put through :func:`road_id.resampling.resample`
(six channels plus speed), the whole :func:`road_id.signals.from_imu` conversion (IMU 0.6 / 0.3 /
0.25 m off the centroid), its streaming counterpart fed in 20 ms and 200 ms chunks (a fixed cost
per call of about 0.5-1 ms dominates at 20 ms), and the learned identifier
(a small projected GRNN trained here) on the converted record. The baseline, timed in the same
run, is ``np.interp`` of the same seven channels onto the same grid: the cheapest resampler there
is (no anti-alias, no gap handling); every figure is also given as a ratio to it.
Run: ``.venv/bin/python -m benchmarks resample``.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from benchmarks._timing import best_time
from road_id.identification.identify import identify_measurements
from road_id.identification.learned import LearnedIdentifier
from road_id.identification.training import TrainingSpec, train
from road_id.model.iso8608 import class_gd_n0
from road_id.model.road import make_profile
from road_id.model.simulation import simulate_drive
from road_id.model.vehicle import load_vehicle
from road_id.resampling import grid_rate_hz, resample
from road_id.signals import from_imu
from road_id.streaming import ImuStreamConverter

RATES_HZ = (100.0, 400.0, 1000.0)
DURATION_S = 60.0
CHUNKS_S = (
    0.02,
    0.2,
)  # the node hands samples on every 20 ms; larger chunks show the per-call cost
SPEED_KMH = 80.0


def _stream(vehicle, rate: float, irregular: bool):
    u = SPEED_KMH / 3.6
    road = make_profile(class_gd_n0("C"), u * DURATION_S + 20.0, seed=7, x0_m=-10.0)
    return simulate_drive(
        vehicle,
        road,
        u,
        duration_s=DURATION_S,
        rate_hz=rate,
        noise=0.03,
        seed=7,
        start_m=0.0,
        jitter_s=2e-4 if irregular else 0.0,
        drop_fraction=0.01 if irregular else 0.0,
    )


def _baseline(drive) -> np.ndarray:
    t = drive.time_s
    grid = t[0] + np.arange(int((t[-1] - t[0]) * grid_rate_hz(drive.rate_hz)) + 1) / grid_rate_hz(
        drive.rate_hz
    )
    cols = np.column_stack([drive.specific_force, drive.gyro, drive.speed_mps])
    return np.column_stack([np.interp(grid, t, cols[:, j]) for j in range(cols.shape[1])])


def _streamed(drive, pose, chunk_s: float) -> int:
    conv = ImuStreamConverter(drive.rate_hz, pose=pose)
    step = max(1, int(chunk_s * drive.rate_hz))
    n = 0
    for i in range(0, len(drive), step):
        n += len(
            conv.push(
                drive.time_s[i : i + step],
                drive.speed_mps[i : i + step],
                drive.specific_force[i : i + step],
                drive.gyro[i : i + step],
            )
        )
    return n


def main() -> None:
    """Print the cost table."""
    vehicle = dataclasses.replace(load_vehicle(), imu_position_m=(0.6, 0.3, 0.25))
    pose = vehicle.imu_pose
    print("training a small projected GRNN for the identifier figures (IMU, 60-100 km/h, class C)")
    model = LearnedIdentifier(
        train(
            vehicle,
            TrainingSpec(
                method="grnn",
                speeds_kmh=(60.0, 80.0, 100.0),
                classes=("C",),
                length_m=600.0,
                source="imu",
                n_centres=2000,
            ),
        )
    )
    print(f"{'stream':>28s} {'samples':>8s} | us per input sample (ratio to np.interp baseline)")
    header = ("baseline", "resample", "from_imu", "stream 20ms", "stream 200ms", "grnn")
    print(f"{'':>28s} {'':>8s} | " + " ".join(f"{h:>17s}" for h in header))
    for rate in RATES_HZ:
        for irregular in (False, True):
            drive = _stream(vehicle, rate, irregular)
            n = len(drive)
            chans = np.column_stack([drive.specific_force, drive.gyro])
            m = from_imu(
                drive.time_s,
                drive.speed_mps,
                drive.specific_force,
                drive.gyro,
                pose=pose,
                input_rate_hz=rate,
            )
            times = {
                "baseline": best_time(lambda: _baseline(drive)),
                "resample": best_time(
                    lambda: resample(
                        drive.time_s, chans, held=drive.speed_mps[:, None], input_rate_hz=rate
                    )
                ),
                "from_imu": best_time(
                    lambda: from_imu(
                        drive.time_s,
                        drive.speed_mps,
                        drive.specific_force,
                        drive.gyro,
                        pose=pose,
                        input_rate_hz=rate,
                    )
                ),
                "stream 20ms": best_time(lambda: _streamed(drive, pose, CHUNKS_S[0]), repeat=1),
                "stream 200ms": best_time(lambda: _streamed(drive, pose, CHUNKS_S[1]), repeat=1),
                "grnn": best_time(lambda: identify_measurements(model, m), repeat=1),
            }
            base = times["baseline"]
            label = f"{rate:g} Hz " + ("0.2 ms jitter, 1 % drops" if irregular else "uniform")
            print(
                f"{label:>28s} {n:>8d} | "
                + " ".join(f"{1e6 * times[h] / n:8.2f} ({times[h] / base:5.1f}x)" for h in header)
            )


if __name__ == "__main__":
    main()
