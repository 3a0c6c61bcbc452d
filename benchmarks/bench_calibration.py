"""Calibration: time to fit the car to 3 km of 1 kHz data, and the online tracker's CPU share.

Baseline: the exact simulator producing the same record, measured in the same run. The record is
a held-out drive of the micro car with a +22 % payload (80 km/h, class C, 3 % noise); the fit
gets the book car. Prints the offline fit's time (spectra + likelihood fit) with and without
roll, the online tracker's cost per second of 1 kHz driving (0.1 s chunks, a refit every 250 m)
and the fitted mass against the true 1.22.
"""

from __future__ import annotations

import time

from road_id.calibration import calibrate, scaled_vehicle
from road_id.calibration.online import OnlineCalibrator
from road_id.model.iso8608 import class_gd_n0
from road_id.model.road import make_profile
from road_id.model.simulation import simulate_drive
from road_id.model.vehicle import load_vehicle
from road_id.signals import from_drive

SPEED_KMH = 80.0
LENGTH_M = 3000.0
SEED = 970_001  # a road no test or setting was chosen on


def main() -> None:
    """Time the offline fit and the online tracker on one record and print the results."""
    book = load_vehicle()
    truth = scaled_vehicle(book, {"mass": 1.22})
    u = SPEED_KMH / 3.6
    road = make_profile(class_gd_n0("C"), LENGTH_M + 20.0, seed=SEED, x0_m=-10.0)
    start = time.perf_counter()
    drive = simulate_drive(
        truth, road, u, duration_s=LENGTH_M / u, noise=0.03, seed=SEED, start_m=0.0
    )
    simulator_s = time.perf_counter() - start
    n, duration = len(drive), float(drive.time_s[-1])
    print(
        f"record: {LENGTH_M:.0f} m at {SPEED_KMH:.0f} km/h, class C, 3 % noise, {n} samples "
        f"at 1 kHz, +22 % payload"
    )
    print(f"baseline  exact simulator: {simulator_s:6.2f} s")
    for use_roll in (False, True):
        m = from_drive(drive, use_roll=use_roll)
        start = time.perf_counter()
        cal = calibrate(book, m)
        seconds = time.perf_counter() - start
        mass = cal.estimate("mass")
        print(
            f"offline calibrate ({'roll   ' if use_roll else 'no roll'}): {seconds:6.2f} s, "
            f"{seconds / simulator_s:5.1f}x the simulator, {cal.iterations} iterations; mass "
            f"x{mass.scale:.3f} [{mass.low:.3f}, {mass.high:.3f}] (true 1.220)"
        )
    tracker = OnlineCalibrator(book, drive.rate_hz)
    chunk = 100
    start = time.perf_counter()
    for i in range(0, n, chunk):
        tracker.push(
            drive.time_s[i : i + chunk],
            drive.speed_mps[i : i + chunk],
            drive.body_acc[i : i + chunk],
        )
    online_s = time.perf_counter() - start
    status = tracker.status
    print(
        f"online tracker (0.1 s chunks, refit every {tracker.refit_every_m:g} m): "
        f"{online_s:6.2f} s for {duration:.0f} s of driving = {100 * online_s / duration:.2f} % "
        f"of one core; {online_s / simulator_s:5.1f}x the simulator; {status.state}, mass "
        f"x{status.calibration.estimate('mass').scale:.3f}"
    )


if __name__ == "__main__":
    main()
