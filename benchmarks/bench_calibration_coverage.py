"""Are the calibration's 95 % intervals honest? Their coverage over many held-out drives.

For each configuration (a true car, what measures it) ``N_DRIVES`` drives of 2.5 km on fresh
class C roads (filtered white noise at the class's geometric mean), each at its own speed drawn
uniformly in 60-90 km/h, 3 % noise, sampled at 500 Hz, are calibrated on the book car
(``mass,damping,tyre``). Per parameter it prints the z-scores ``log(estimate / true) / sd``:
their mean, their RMS and the share of 95 % intervals that hold the truth. An RMS of 1 is an
honest interval; the range printed alongside is where the RMS of ``N_DRIVES`` standard normal
z-scores falls 95 % of the time, so a deviation inside it is sampling scatter, not a defect.

Opt-in (several minutes): ``python -m benchmarks calibration_coverage``.
"""

from __future__ import annotations

import time

import numpy as np
from scipy import stats

from road_id.calibration import calibrate
from road_id.calibration.errors import NotConverged
from road_id.calibration.parameters import scaled_vehicle
from road_id.model.iso8608 import class_gd_n0
from road_id.model.road import make_profile
from road_id.model.simulation import ImuModel, simulate_drive
from road_id.model.vehicle import load_vehicle
from road_id.signals import ImuChannels, Measurements, from_drive

N_DRIVES = 40
SEED_BASE = 960_000  # used by no test, training or evaluation range
LENGTH_M = 2500.0
RATE_HZ = 500.0
OFF_CENTROID_M = (0.6, -0.35, 0.25)
MIX = {"mass": 1.13, "damping_front": 0.8, "damping_rear": 0.8, "tyre": 0.9}
PAYLOAD = {"mass": 1.22}
#: (label, true scales, source 'imu' or 'body', IMU position in body axes from the centroid, m)
CONFIGURATIONS = (
    ("mix, IMU off the centroid", MIX, "imu", OFF_CENTROID_M),
    ("mix, IMU at the centroid", MIX, "imu", (0.0, 0.0, 0.0)),
    ("mix, body accelerations", MIX, "body", (0.0, 0.0, 0.0)),
    ("payload +22 %, IMU at the centroid", PAYLOAD, "imu", (0.0, 0.0, 0.0)),
)


def _measurements(scales: dict, source: str, position, k: int) -> Measurements:
    """Drive ``k``: the IMU's own channels (the rates as measured) or the body accelerations."""
    truth = scaled_vehicle(load_vehicle(), scales)
    u = (60.0 + 30.0 * np.random.default_rng(SEED_BASE + k).random()) / 3.6
    road = make_profile(class_gd_n0("C"), LENGTH_M + 20.0, seed=SEED_BASE + k, x0_m=-10.0)
    drive = simulate_drive(
        truth,
        road,
        u,
        duration_s=LENGTH_M / u,
        rate_hz=RATE_HZ,
        noise=0.03,
        seed=SEED_BASE + k,
        start_m=0.0,
        imu=ImuModel(position_m=tuple(position)),
    )
    if source == "body":
        return from_drive(drive, use_roll=True)
    return Measurements(
        drive.time_s,
        drive.speed_mps,
        drive.body_acc,
        True,
        np.ones(len(drive), dtype=bool),
        imu=ImuChannels(drive.specific_force, drive.gyro, np.asarray(position, dtype=float)),
        input_rate_hz=drive.rate_hz,
    )


def coverage(scales: dict, source: str, position) -> tuple[dict[str, np.ndarray], int]:
    """Return the z-scores per parameter over the drives, and how many fits did not converge."""
    book = load_vehicle()
    z: dict[str, list[float]] = {}
    failed = 0
    for k in range(N_DRIVES):
        try:
            cal = calibrate(book, _measurements(scales, source, position, k))
        except NotConverged:
            failed += 1
            continue
        for e in cal.estimates:
            sd = np.log(e.high / e.low) / (2 * 1.959964)
            true_scale = scales.get(e.parameter.name, 1.0)
            z.setdefault(e.parameter.name, []).append(float(np.log(e.scale / true_scale) / sd))
    return {k: np.asarray(v) for k, v in z.items()}, failed


def main() -> None:
    """Print, per configuration and parameter, the z-score mean, RMS and interval coverage."""
    low, high = (np.sqrt(stats.chi2.ppf(q, N_DRIVES) / N_DRIVES) for q in (0.025, 0.975))
    print(f"{N_DRIVES} drives each; RMS of honest z-scores: 95 % within [{low:.2f}, {high:.2f}]")
    for label, scales, source, position in CONFIGURATIONS:
        start = time.perf_counter()
        z, failed = coverage(scales, source, position)
        print(f"  {label} ({time.perf_counter() - start:.0f} s, {failed} not converged)")
        for name, v in z.items():
            print(
                f"    {name:14s} z mean {v.mean():+.2f}  RMS {np.sqrt(np.mean(v**2)):.2f}  "
                f"95 % interval holds the truth {100 * np.mean(np.abs(v) <= 1.959964):.0f} %"
            )
