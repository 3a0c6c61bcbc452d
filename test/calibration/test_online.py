"""The online tracker: fed 0.1 s chunks it reaches the offline fit, and forgets on a stop."""

from __future__ import annotations

from concurrent.futures import Executor, Future

import numpy as np
import pytest

from road_id.calibration import calibrate
from road_id.calibration.compare import response_error
from road_id.calibration.online import OnlineCalibrator
from road_id.model.vehicle import load_vehicle
from test.calibration.cases import CASES, case_drive, case_measurements, true_car

BOOK = load_vehicle()
RATE_HZ = 500.0
CHUNK = 50  # 0.1 s


def _stream(tracker: OnlineCalibrator, drive, stop: int | None = None) -> float | None:
    """Push a drive; returns the distance at which the tracker first reported convergence."""
    first = None
    for i in range(0, len(drive) if stop is None else stop, CHUNK):
        status = tracker.push(
            drive.time_s[i : i + CHUNK],
            drive.speed_mps[i : i + CHUNK],
            drive.body_acc[i : i + CHUNK],
        )
        if status.converged and first is None:
            first = float(drive.distance_m[min(i + CHUNK, len(drive)) - 1])
    return first


def test_the_tracker_reaches_the_offline_fit_within_3_km():
    drive = case_drive("mix", RATE_HZ)
    tracker = OnlineCalibrator(BOOK, RATE_HZ)
    first = _stream(tracker, drive)
    assert first is not None and first <= 3000.0
    status = tracker.status
    assert status.converged and status.calibration is not None
    offline = calibrate(BOOK, case_measurements("mix"))
    for on, off in zip(status.calibration.estimates, offline.estimates):
        assert on.scale == pytest.approx(off.scale, rel=0.01)
        assert on.low == pytest.approx(off.low, rel=0.01)
    assert response_error(status.calibration.fitted, true_car(CASES["mix"])) <= 0.05
    values = status.diagnostic_values()
    assert values["state"] == "converged" and values["mass_low_95"] < values["mass_scale"]
    assert all(isinstance(v, (str, int, float)) for v in values.values())


def test_a_long_standstill_forgets_the_load_and_the_next_drive_is_fitted_afresh():
    tracker = OnlineCalibrator(BOOK, RATE_HZ)
    _stream(tracker, case_drive("payload", RATE_HZ))
    assert tracker.status.calibration.estimate("mass").low > 1.1  # the payload is seen
    t0 = float(case_drive("payload", RATE_HZ).time_s[-1])
    t = t0 + np.arange(1, int(70 * RATE_HZ)) / RATE_HZ
    rng = np.random.default_rng(3)
    for i in range(0, t.size, CHUNK):
        tracker.push(
            t[i : i + CHUNK],
            np.zeros(t[i : i + CHUNK].size),
            0.01 * rng.standard_normal((t[i : i + CHUNK].size, 3)),
        )
    assert tracker.status.state == "collecting" and "standstill" in tracker.status.message
    assert tracker.window_distance_m == 0.0
    book_drive = case_drive("book", RATE_HZ)
    later = type(book_drive)(**{**book_drive.__dict__, "time_s": book_drive.time_s + t[-1] + 0.01})
    _stream(tracker, later, stop=int(1600.0 / (CASES["book"].speed_kmh / 3.6) * RATE_HZ))
    mass = tracker.status.calibration.estimate("mass")
    assert mass.low <= 1.0 <= mass.high  # the unladen car again


def test_a_forgetting_factor_widens_the_intervals_honestly():
    drive = case_drive("dampers", RATE_HZ)
    plain = OnlineCalibrator(BOOK, RATE_HZ, refit_every_m=1e9, min_distance_m=1e9)
    faded = OnlineCalibrator(
        BOOK, RATE_HZ, forgetting_per_km=0.5, refit_every_m=1e9, min_distance_m=1e9
    )
    for tracker in (plain, faded):
        _stream(tracker, drive)
        tracker.min_distance_m = 0.0
        tracker.refit()
    for a, b in zip(plain.status.calibration.estimates, faded.status.calibration.estimates):
        assert np.log(b.high / b.low) > 1.1 * np.log(a.high / a.low)
        assert b.low <= CASES["dampers"].scales.get(b.parameter.name, 1.0) <= b.high


class _ManualExecutor(Executor):
    """Runs submitted refits only when told: a background refit, deterministically."""

    def __init__(self) -> None:
        self.jobs: list = []

    def submit(self, fn, /, *args, **kwargs) -> Future:
        future: Future = Future()
        self.jobs.append((future, fn, args))
        return future

    def run_all(self) -> None:
        for future, fn, args in self.jobs:
            future.set_result(fn(*args))
        self.jobs.clear()


def test_a_background_refit_is_taken_when_done_and_dropped_after_a_reset():
    drive = case_drive("mix", RATE_HZ)
    executor = _ManualExecutor()
    tracker = OnlineCalibrator(BOOK, RATE_HZ, executor=executor)
    _stream(tracker, drive)
    assert len(executor.jobs) == 1  # one refit at a time; push went on cutting segments
    assert tracker.status.state == "collecting"  # nothing fitted in push itself
    executor.run_all()
    status = tracker.wait()
    assert status.calibration is not None and status.converged
    truth = CASES["mix"].scales
    assert all(e.low <= truth[e.parameter.name] <= e.high for e in status.calibration.estimates)
    # A refit started before a reset belongs to the old load: its result is dropped.
    tracker.refit_every_m = 0.0
    tracker.push(drive.time_s[-CHUNK:] + 1e-3, drive.speed_mps[-CHUNK:], drive.body_acc[-CHUNK:])
    assert len(executor.jobs) == 1
    tracker.reset()
    executor.run_all()
    assert tracker.wait().state == "collecting" and tracker.status.calibration is None
