"""Fleet batch throughput: speed-up from 1 to 2 Dask workers, hours of driving per core-minute.

Eight 1.5 km drives along the default route (200 Hz body layout, 3 % noise, 50-90 km/h) are
processed by ``run_batch`` on a local cluster of 1 and then 2 worker processes (one thread
each), into fresh databases, for each identifier in ``METHODS``. Times are wall times of the
batch alone (the cluster is started before the clock); the speed-up is the ratio of the two
measured in this run. Hours of driving per core-minute are given two ways: per minute of the
workers' own CPU time in the tasks (what a dedicated core achieves, insensitive to other load)
and per wall minute times the number of workers (what this machine delivered). The load average
is printed because the benchmark machine is shared: on a busy 2-core machine two workers cannot
reach 2x.
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

from road_id.fleet.batch import DriveJob, run_batch
from road_id.fleet.cluster import connect
from road_id.fleet.simulate import route_road, simulate_route_drive
from road_id.io.drive_csv import write_drive_csv
from road_id.io.route import read_route
from road_id.model.vehicle import load_vehicle

N_DRIVES, LENGTH_M = 8, 1500.0
SPEEDS_KMH = (50.0, 60.0, 70.0, 80.0, 90.0)
METHODS = ("grnn-smoother", "kalman", "grnn")


def _drives(folder: Path) -> tuple[list[DriveJob], float]:
    route, vehicle = read_route("default"), load_vehicle()
    road = route_road(route, 256e-6, 7, vehicle.wheelbase_m)
    jobs, seconds = [], 0.0
    for i in range(N_DRIVES):
        speed = SPEEDS_KMH[i % len(SPEEDS_KMH)] / 3.6
        run = simulate_route_drive(
            vehicle, route, road, speed, rate_hz=200.0, noise=0.03, seed=i, length_m=LENGTH_M
        )
        path = folder / f"d{i}.csv"
        write_drive_csv(path, run.drive, fixes=(run.fix_time_s, run.lat_deg, run.lon_deg))
        jobs.append(DriveJob(str(path)))
        seconds += run.drive.time_s[-1]
    return jobs, seconds


def _timed(jobs: list[DriveJob], workers: int, method: str, out: Path) -> tuple[float, float]:
    client = connect(None, workers, None, False)
    try:
        client.wait_for_workers(workers)
        start = time.perf_counter()
        summary = run_batch(jobs, out, read_route("default"), client, method=method)
        elapsed = time.perf_counter() - start
    finally:
        cluster = client.cluster
        client.close()
        cluster.close()
    assert len(summary.done) == len(jobs), summary.failed
    return elapsed, summary.cpu_s


def main() -> None:
    """Time the batch on 1 and 2 workers for each identifier and print the results."""
    with tempfile.TemporaryDirectory(prefix="bench_fleet_") as tmp:
        folder = Path(tmp)
        jobs, driving_s = _drives(folder)
        print(
            f"   {N_DRIVES} drives x {LENGTH_M:.0f} m, {driving_s / 3600:.3f} h of driving; "
            f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores"
        )
        for method in METHODS:
            runs = {n: _timed(jobs, n, method, folder / f"{method}{n}") for n in (1, 2)}
            hours = driving_s / 3600
            for n, (t, cpu) in runs.items():
                print(
                    f"   {method:13s} {n} worker(s): wall {t:7.1f} s ({driving_s / t:5.0f}x real "
                    f"time), {hours / (t * n / 60):6.2f} h of driving per core-minute of wall "
                    f"time, {hours / (cpu / 60):6.2f} per core-minute of task CPU"
                )
            print(
                f"   {method:13s} speed-up 1 -> 2 workers: {runs[1][0] / runs[2][0]:.2f}x "
                f"(load average now {os.getloadavg()[0]:.1f})"
            )


if __name__ == "__main__":
    main()
