"""Calibration: time to fit the car to 3 km of 1 kHz data, and the online tracker's CPU share.

Baseline: the exact simulator producing the same record, measured in the same run. The record is
a held-out drive of the micro car with a +22 % payload (80 km/h, class C, 3 % noise); the fit
gets the book car. Prints the offline fit's time (spectra + likelihood fit) with and without
roll, the online tracker's cost per second of 1 kHz driving (0.1 s chunks, a refit every 250 m)
and the fitted mass against the true 1.22. Then the node's identification path with
``calibrate:=true`` (``kalman`` in a :class:`CalibratingIdentifier`, 20-sample chunks as the
node batches them, the switch to the fitted car and its handover included) against the same
path without calibration, in the same run.
"""

from __future__ import annotations

import time

from road_id.calibration import calibrate, scaled_vehicle
from road_id.calibration.online import OnlineCalibrator
from road_id.identification.calibrating_stream import CalibratingIdentifier
from road_id.identification.model_based import KalmanIdentifier
from road_id.identification.online import OnlineIdentifier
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

    m = from_drive(drive, use_roll=False)
    plain_s, _ = _identify(OnlineIdentifier(KalmanIdentifier(book), drive.rate_hz), m)
    calibrating = OnlineIdentifier(
        CalibratingIdentifier(KalmanIdentifier(book), book), drive.rate_hz
    )
    calibrating_s, points = _identify(calibrating, m)
    print(
        f"identification path, kalman, 20-sample chunks: {plain_s:6.2f} s without calibration "
        f"({100 * plain_s / duration:.1f} % of one core), {calibrating_s:6.2f} s with it "
        f"({100 * calibrating_s / duration:.1f} %, {calibrating_s / plain_s:4.2f}x; "
        f"{calibrating.stream.switches} switch(es), {points} points)"
    )


def _identify(online: OnlineIdentifier, m) -> tuple[float, int]:
    """CPU seconds to identify ``m`` in 20-sample chunks, and the points published."""
    points, chunk = 0, 20
    start = time.process_time()
    for i in range(0, len(m), chunk):
        s = slice(i, i + chunk)
        out = online.push(m.time_s[s], m.speed_mps[s], m.body_acc[s], valid=m.valid[s])
        points += sum(len(e) for e in out)
    return time.process_time() - start, points


if __name__ == "__main__":
    main()
