"""The distance-stepped smoother with steady-state gains (the default) against the exact one.

Held-out roads (seeds 20101 and up, never used to choose settings); scored as in
test_kalman.py (0.5-30 m band, 30 m discarded at each end).
"""

from __future__ import annotations

import sys
from collections import deque
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from road_id.identification.kalman import KalmanConfig, KalmanRoadEstimator, RoadEstimate
from road_id.identification.kalman.distance_smoother import DistanceKalman, steady_cutoff
from road_id.identification.kalman.drift import ACCEL_STEPS, calm_speed
from road_id.identification.kalman.smoother import RoadKalman
from road_id.model.iso8608 import class_gd_n0
from road_id.model.road import make_profile
from road_id.model.simulation import simulate_drive

sys.path.insert(0, str(Path(__file__).parent))
from test_kalman import VEHICLE, _chunks, _drive, _error, _true_noise  # noqa: E402

EXACT = KalmanConfig(steady_state=False)


def _stream(config: KalmanConfig, drive, acc, seed: int):
    stream = KalmanRoadEstimator(VEHICLE, config)
    parts = [
        stream.push(drive.time_s[sl], drive.speed_mps[sl], acc[sl])
        for sl in _chunks(len(drive), np.random.default_rng(seed))
    ]
    return stream, RoadEstimate.concatenate(parts + [stream.finish()])


def test_fast_matches_the_exact_smoother_within_0002():
    drive = _drive(80, "C", seed=20101, length_m=300)
    exact = KalmanRoadEstimator(VEHICLE, EXACT).estimate(
        drive.time_s, drive.speed_mps, drive.body_acc
    )
    stream, fast = _stream(KalmanConfig(), drive, drive.body_acc, seed=7)
    assert isinstance(stream._filter, DistanceKalman)
    assert stream._filter.n_steady > 0.3 * stream._filter.k  # the steady gains were used
    np.testing.assert_allclose(fast.distance_m, exact.distance_m, atol=1e-9)
    assert abs(_error(fast, drive) - _error(exact, drive)) <= 0.002
    # On the steady stretch the sigma is close to the time-stepped smoother's with the same
    # priors: measured 0.5-11.5 % above it (a different filter: one step per 0.1 m, the
    # anti-alias output read at that instant), never below it by more than rounding.
    steady = slice(len(fast) // 2, len(fast) - 700)
    ratio = fast.sigma_avg_m[steady] / exact.sigma_avg_m[steady]
    assert np.all(ratio > 0.98) and np.all(ratio < 1.15)


def test_fast_streaming_equals_offline_across_a_gap():
    drive = _drive(90, "C", seed=20102, length_m=300)
    acc = drive.body_acc.copy()
    acc[6000:6100, 0] = np.nan  # 0.1 s of one channel: the filter leaves its steady state
    config = KalmanConfig(noise_std=_true_noise(drive), estimate_gd=False)
    offline = KalmanRoadEstimator(VEHICLE, config).estimate(drive.time_s, drive.speed_mps, acc)
    stream, online = _stream(config, drive, acc, seed=8)
    for field in ("distance_m", "time_s", "avg_m", "sigma_avg_m", "missing"):
        np.testing.assert_allclose(getattr(online, field), getattr(offline, field), atol=1e-9)
    gap = (offline.distance_m >= drive.distance_m[6000]) & (
        offline.distance_m <= drive.distance_m[6099]
    )
    assert gap.any() and offline.missing[gap].all()
    assert np.all(np.isfinite(offline.avg_m)) and np.all(np.isfinite(offline.sigma_avg_m))
    filt = stream._filter
    assert isinstance(filt, DistanceKalman)
    clean, _ = _stream(config, drive, drive.body_acc, seed=8)
    # The filter returns to its steady state after the gap (a few hundred steps at most).
    assert clean._filter.n_steady - 600 < filt.n_steady < clean._filter.n_steady


@pytest.mark.parametrize("kmh", [20.0])
def test_a_slow_record_keeps_the_time_stepped_filter(kmh: float):
    drive = _drive(kmh, "C", seed=20103, length_m=60)
    assert steady_cutoff(drive.speed_mps, 0.1) is None
    stream = KalmanRoadEstimator(VEHICLE)
    stream.push(drive.time_s, drive.speed_mps, drive.body_acc)
    assert type(stream._filter) is RoadKalman
    fast = stream.finish()
    assert fast is not None and np.all(np.isfinite(fast.avg_m))


def test_a_jittery_speed_keeps_the_steady_state():
    # An odometer's speed with 0.05 m/s of white noise at 1 kHz: the cells' durations jitter
    # by about 0.1 %; the filter stays on its bin's steady state through it.
    drive = _drive(80, "C", seed=20104, length_m=400)
    speed = drive.speed_mps + np.random.default_rng(3).normal(0.0, 0.05, len(drive))
    exact = KalmanRoadEstimator(VEHICLE, EXACT).estimate(drive.time_s, speed, drive.body_acc)
    fast = KalmanRoadEstimator(VEHICLE).estimate(drive.time_s, speed, drive.body_acc)
    config = KalmanConfig(noise_std=_true_noise(drive), estimate_gd=False)
    offline = KalmanRoadEstimator(VEHICLE, config).estimate(drive.time_s, speed, drive.body_acc)
    drive_jittery = replace(drive, speed_mps=speed)
    stream, online = _stream(config, drive_jittery, drive.body_acc, seed=9)
    assert stream._filter.n_steady > 0.3 * stream._filter.k
    np.testing.assert_allclose(online.avg_m, offline.avg_m, atol=1e-9)
    assert abs(_error(fast, drive) - _error(exact, drive)) <= 0.002


def test_a_200hz_record_is_distance_stepped_within_0002():
    # Not decimated: filtered at its own rate and read through the pre-emphasis (grid_feed).
    # Measured on seed 40001 (500 m): 0.0202 -> 0.0215 at 80 km/h, 0.0221 -> 0.0225 at 60 km/h;
    # without the pre-emphasis +0.0056 and +0.0018.
    u = 80.0 / 3.6
    road = make_profile(class_gd_n0("C"), 300.0 + 2 * VEHICLE.wheelbase_m + 40.0, seed=20105)
    drive = simulate_drive(
        VEHICLE, road, u, duration_s=300.0 / u, rate_hz=200.0, noise=0.05, seed=20105
    )
    exact = KalmanRoadEstimator(VEHICLE, EXACT).estimate(
        drive.time_s, drive.speed_mps, drive.body_acc
    )
    fast = KalmanRoadEstimator(VEHICLE).estimate(drive.time_s, drive.speed_mps, drive.body_acc)
    assert abs(_error(fast, drive) - _error(exact, drive)) <= 0.002
    # A gap of 0.2 s (40 samples) is no measurement (flagged), and streaming equals offline.
    acc = drive.body_acc.copy()
    acc[2000:2040] = np.nan
    offline = KalmanRoadEstimator(VEHICLE).estimate(drive.time_s, drive.speed_mps, acc)
    stream, online = _stream(KalmanConfig(), drive, acc, seed=11)
    assert isinstance(stream._filter, DistanceKalman)
    assert stream._filter.n_steady > 0.3 * stream._filter.k
    for field in ("distance_m", "avg_m", "sigma_avg_m", "missing"):
        np.testing.assert_allclose(getattr(online, field), getattr(offline, field), atol=1e-9)
    gap = (offline.distance_m > drive.distance_m[2000]) & (
        offline.distance_m < drive.distance_m[2039]
    )
    assert gap.any() and offline.missing[gap].all()
    # ... and so is what the anti-alias filter's memory holds of it (1.8 m after it), as at the
    # record's start, where the filter starts from rest (1.7 m): nothing else.
    near = (offline.distance_m < 2.0) | (
        (offline.distance_m > drive.distance_m[2000] - 0.5)
        & (offline.distance_m < drive.distance_m[2039] + 2.0)
    )
    assert not offline.missing[~near].any()
    assert np.all(np.isfinite(offline.avg_m)) and np.all(np.isfinite(offline.sigma_avg_m))


def _drift(time_s):
    """75 km/h drifting up at a peak of 0.08 m/s^2 (a cosine of 5 km/h amplitude)."""
    amplitude = 5.0 / 3.6
    return 75.0 / 3.6 + amplitude * (1.0 - np.cos(0.08 / amplitude * np.asarray(time_s)))


def test_a_drifting_speed_runs_on_scheduled_steady_states_within_0002():
    # The speed drifts (75 -> 78 km/h in 20 s): the speed's own bin changes every 20-50 steps,
    # too often to settle on it; the filter runs on the steady state of the scheduled bin
    # (0.2 % of speed apart) nearest to the speed instead of the time-varying filter.
    drive = _drive(77, "C", seed=20106, length_m=440, speed=_drift, duration_s=20.0)
    exact = KalmanRoadEstimator(VEHICLE, EXACT).estimate(
        drive.time_s, drive.speed_mps, drive.body_acc
    )
    config = KalmanConfig(noise_std=_true_noise(drive), estimate_gd=False)
    offline_est = KalmanRoadEstimator(VEHICLE, config)
    offline = RoadEstimate.concatenate(
        [offline_est.push(drive.time_s, drive.speed_mps, drive.body_acc), offline_est.finish()]
    )
    filt = offline_est._filter
    assert isinstance(filt, DistanceKalman)
    assert filt.n_steady > 0.4 * filt.k
    assert filt.table.n_dare + filt.table.n_newton <= 40  # about one per 0.2 % of speed
    stream, online = _stream(config, drive, drive.body_acc, seed=12)
    for field in ("distance_m", "avg_m", "sigma_avg_m", "missing"):
        np.testing.assert_allclose(getattr(online, field), getattr(offline, field), atol=1e-9)
    fast = KalmanRoadEstimator(VEHICLE).estimate(drive.time_s, drive.speed_mps, drive.body_acc)
    assert abs(_error(fast, drive) - _error(exact, drive)) <= 0.002


@pytest.mark.parametrize(
    ("accel", "calm"), [(0.05, True), (0.09, True), (0.2, False), (2.0, False)]
)
def test_scheduling_needs_a_calm_speed(accel: float, calm: bool):
    # The speed's change over the last ACCEL_STEPS steps (0.005 s each at 20 m/s): scheduled
    # steady states below MAX_SCHEDULED_ACCEL_MPS2 (0.1 m/s^2), the exact filter above it.
    speeds = deque(maxlen=ACCEL_STEPS)
    for i in range(ACCEL_STEPS):
        assert not calm_speed(speeds, 0.005 * i, 20.0 + accel * 0.005 * i)  # too few steps yet
        speeds.append((0.005 * i, 20.0 + accel * 0.005 * i))
    t = 0.005 * ACCEL_STEPS
    assert calm_speed(speeds, t, 20.0 + accel * t) is calm
    assert calm_speed(speeds, t, 20.0 - accel * t) is calm  # braking alike
