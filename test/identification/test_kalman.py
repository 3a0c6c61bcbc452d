"""Model-based road estimator (Kalman filter + fixed-lag smoother) against simulated ground truth.

Every road here is held out: its seed (20001 and up) was never used while the estimator's
settings were chosen. Accuracy is scored as docs/identifiability.md sections 1-2 describe:
estimate and truth on the same 0.05 m distance grid, both band-passed 0.5-30 m, 30 m discarded
at each end.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from road_id.errors import ConfigError, UserError
from road_id.evaluation.metrics import score
from road_id.identification.kalman import (
    KalmanConfig,
    KalmanRoadEstimator,
    RoadEstimate,
    _Decimator,
    _RoadKalman,
    estimate_gd_n0,
    estimate_noise_std,
)
from road_id.identification.targets import bandpass_distance, to_distance_grid
from road_id.model.iso8608 import class_gd_n0
from road_id.model.road import make_profile
from road_id.model.simulation import Drive, noise_from_fraction, simulate_drive
from road_id.model.vehicle import load_vehicle

VEHICLE = load_vehicle()
GRID = 0.05


def _drive(
    kmh: float,
    iso_class: str,
    seed: int,
    length_m: float = 400.0,
    noise: float = 0.05,
    speed=None,
    duration_s: float | None = None,
) -> Drive:
    u = kmh / 3.6
    road = make_profile(
        class_gd_n0(iso_class), length_m + 2 * VEHICLE.wheelbase_m + 40.0, seed=seed
    )
    return simulate_drive(
        VEHICLE,
        road,
        u if speed is None else speed,
        duration_s=duration_s or length_m / u,
        noise=noise,
        seed=seed,
    )


def _error(est: RoadEstimate, drive: Drive, track: str = "avg") -> float:
    """Relative RMS error, 0.5-30 m band, of a track estimate against the simulated road."""
    grid, values = to_distance_grid(est.distance_m, getattr(est, f"{track}_m"), GRID)
    left, right = drive.road.at(drive.road_offset_m + grid)
    truth = {"avg": 0.5 * (left + right), "left": left, "right": right}[track]
    keep = slice(int(30 / GRID), -int(30 / GRID))
    return score(
        bandpass_distance(values, GRID)[keep], bandpass_distance(truth, GRID)[keep]
    ).relative_rms_error


def _true_noise(drive: Drive, fraction: float = 0.05) -> tuple[float, float, float]:
    return tuple(float(v) for v in noise_from_fraction(fraction, drive.body_acc_true))


# --------------------------------------------------------------------------- accuracy
def test_axle_average_80kmh_class_c():
    drive = _drive(80, "C", seed=20001, length_m=600)
    est = KalmanRoadEstimator(VEHICLE).estimate(drive.time_s, drive.speed_mps, drive.body_acc)
    assert _error(est, drive) <= 0.03
    # Output: a uniform distance grid from the first sample, never NaN, left = right without roll.
    assert est.distance_m[0] == 0.0
    np.testing.assert_allclose(np.diff(est.distance_m), 0.1, atol=1e-9)
    assert np.all(np.diff(est.time_s) > 0)
    for field in dataclasses.fields(RoadEstimate):
        values = getattr(est, field.name)
        assert values.shape == est.distance_m.shape and np.all(np.isfinite(values.astype(float)))
    np.testing.assert_array_equal(est.left_m, est.avg_m)
    np.testing.assert_array_equal(est.right_m, est.avg_m)


@pytest.mark.slow
@pytest.mark.parametrize("kmh", [40, 80, 120])
@pytest.mark.parametrize("iso_class", ["B", "E"])
def test_speed_and_class_sweep(kmh: float, iso_class: str):
    seed = 20100 + 10 * kmh + ord(iso_class)
    drive = _drive(kmh, iso_class, seed=seed, length_m=400)
    est = KalmanRoadEstimator(VEHICLE).estimate(drive.time_s, drive.speed_mps, drive.body_acc)
    assert _error(est, drive) <= 0.03


@pytest.mark.slow
def test_roll_separates_the_tracks():
    drive = _drive(80, "D", seed=20002, length_m=400)
    est = KalmanRoadEstimator(VEHICLE, KalmanConfig(use_roll=True)).estimate(
        drive.time_s, drive.speed_mps, drive.body_acc
    )
    assert _error(est, drive, "left") <= 0.06
    assert _error(est, drive, "right") <= 0.06
    assert _error(est, drive, "avg") <= 0.03
    # Without roll the front-left track is only its axle's average, far worse.
    blind = KalmanRoadEstimator(VEHICLE).estimate(drive.time_s, drive.speed_mps, drive.body_acc)
    assert _error(blind, drive, "left") > 3 * _error(est, drive, "left")


def test_sigma_covers_the_raw_error():
    drive = _drive(80, "C", seed=20003, length_m=300)
    est = KalmanRoadEstimator(VEHICLE).estimate(drive.time_s, drive.speed_mps, drive.body_acc)
    left, right = drive.road.at(drive.road_offset_m + est.distance_m)
    inner = slice(len(est) // 10, -len(est) // 10)
    z = ((est.avg_m - 0.5 * (left + right)) / est.sigma_avg_m)[inner]
    assert 0.3 < np.sqrt(np.mean(z**2)) < 1.5
    assert np.mean(np.abs(z) < 2.0) > 0.9


# --------------------------------------------------------------------------- streaming
def _chunks(n: int, rng: np.random.Generator) -> list[slice]:
    edges = np.unique(np.r_[0, np.sort(rng.integers(1, n, size=40)), n])
    return [slice(a, b) for a, b in zip(edges[:-1], edges[1:])]


def test_streaming_equals_offline():
    drive = _drive(80, "C", seed=20004, length_m=250)
    config = KalmanConfig(noise_std=_true_noise(drive), estimate_gd=False, use_roll=True)
    offline = KalmanRoadEstimator(VEHICLE, config).estimate(
        drive.time_s, drive.speed_mps, drive.body_acc
    )
    stream = KalmanRoadEstimator(VEHICLE, config)
    parts = []
    for sl in _chunks(len(drive), np.random.default_rng(1)):
        parts.append(stream.push(drive.time_s[sl], drive.speed_mps[sl], drive.body_acc[sl]))
    published_before_end = RoadEstimate.concatenate(parts)
    parts.append(stream.finish())
    online = RoadEstimate.concatenate(parts)
    assert published_before_end is not None and 0 < len(published_before_end) < len(online)
    for field in ("distance_m", "time_s", "left_m", "right_m", "avg_m", "sigma_avg_m"):
        np.testing.assert_allclose(
            getattr(online, field), getattr(offline, field), rtol=0, atol=1e-9
        )
    # Streaming publishes with at most lag + two blocks of latency (here 60 m + 2 x 60 m).
    assert published_before_end.distance_m[-1] > drive.distance_m[-1] - 190.0


def test_streaming_with_estimated_priors_is_nearly_offline():
    drive = _drive(80, "C", seed=20005, length_m=300)
    offline = KalmanRoadEstimator(VEHICLE).estimate(drive.time_s, drive.speed_mps, drive.body_acc)
    stream = KalmanRoadEstimator(VEHICLE)
    parts = [
        stream.push(drive.time_s[sl], drive.speed_mps[sl], drive.body_acc[sl])
        for sl in _chunks(len(drive), np.random.default_rng(2))
    ]
    online = RoadEstimate.concatenate(parts + [stream.finish()])
    assert stream.gd_n0_m3 == pytest.approx(class_gd_n0("C"), rel=0.35)
    np.testing.assert_allclose(online.distance_m, offline.distance_m)
    assert _error(online, drive) <= 0.03
    diff = bandpass_distance(online.avg_m - offline.avg_m, 0.1)
    assert np.sqrt(np.mean(diff**2)) < 0.1 * np.std(bandpass_distance(offline.avg_m, 0.1))


# --------------------------------------------------------------------------- robustness
def test_nan_and_inf_samples_are_masked():
    drive = _drive(80, "C", seed=20006, length_m=300)
    acc = drive.body_acc.copy()
    bursts = [slice(3000, 3040), slice(9000, 9200)]  # longer than a few samples: skipped
    for sl in bursts:
        acc[sl, 0] = np.nan
    acc[7000, 0] = np.nan  # single bad samples: bridged before the anti-alias filter
    acc[5000, 2] = np.inf
    acc[:, 1] = np.nan  # the roll channel is not used without roll: it must not matter
    config = KalmanConfig(noise_std=_true_noise(drive))
    est = KalmanRoadEstimator(VEHICLE, config).estimate(drive.time_s, drive.speed_mps, acc)
    for field in dataclasses.fields(RoadEstimate):
        assert np.all(np.isfinite(getattr(est, field.name).astype(float)))
    for sl in bursts:  # the outputs where the front axle was during a gap are flagged
        start, stop = drive.distance_m[sl.start], drive.distance_m[sl.stop - 1]
        assert est.missing[(est.distance_m >= start) & (est.distance_m <= stop)].all()
    for i in (5000, 7000):
        near = np.abs(est.distance_m - drive.distance_m[i]) < 1.0
        assert near.any() and not est.missing[near].any()
    assert est.missing.mean() < 0.05
    assert _error(est, drive) <= 0.04
    stream = KalmanRoadEstimator(VEHICLE, config)
    for sl in _chunks(len(drive), np.random.default_rng(5)):
        stream.push(drive.time_s[sl], drive.speed_mps[sl], acc[sl])
    stream.finish()
    assert stream.n_bridged_samples == 2
    assert stream.n_missing_samples == 40 + 200 + 2


def test_dropped_samples_are_filled_as_missing():
    drive = _drive(60, "C", seed=20007, length_m=200)
    keep = np.ones(len(drive), dtype=bool)
    keep[4000:4030] = False  # a 30 ms gap in the time stamps
    stream = KalmanRoadEstimator(VEHICLE, KalmanConfig(noise_std=_true_noise(drive)))
    est = RoadEstimate.concatenate(
        [
            stream.push(drive.time_s[keep], drive.speed_mps[keep], drive.body_acc[keep]),
            stream.finish(),
        ]
    )
    assert stream.n_missing_samples == 30
    gap = (est.distance_m >= drive.distance_m[4000]) & (est.distance_m <= drive.distance_m[4029])
    assert gap.any() and est.missing[gap].all()
    assert est.distance_m[-1] == pytest.approx(drive.distance_m[-1], abs=0.11)
    assert _error(est, drive) <= 0.04


def test_time_varying_speed_with_a_stop():
    # 3 s standing, accelerating to 100 km/h, braking to a 2 s stop, and off again at 60 km/h.
    def speed(t: np.ndarray) -> np.ndarray:
        return np.interp(
            t, [0, 3, 13, 20, 22, 24, 28, 40], np.array([0, 0, 100, 100, 0, 0, 60, 60]) / 3.6
        )

    drive = _drive(60, "C", seed=20008, length_m=700, speed=speed, duration_s=40.0)
    est = KalmanRoadEstimator(VEHICLE).estimate(drive.time_s, drive.speed_mps, drive.body_acc)
    np.testing.assert_allclose(np.diff(est.distance_m), 0.1, atol=1e-9)
    assert est.distance_m[-1] == pytest.approx(drive.distance_m[-1], abs=0.11)
    assert np.all(np.diff(est.time_s) >= 0)
    for field in dataclasses.fields(RoadEstimate):
        assert np.all(np.isfinite(getattr(est, field.name).astype(float)))
    assert _error(est, drive) <= 0.03


def test_standing_still_publishes_nothing_new_and_does_not_crash():
    drive = _drive(50, "C", seed=20009, length_m=10, speed=0.0, duration_s=3.0)
    stream = KalmanRoadEstimator(VEHICLE, KalmanConfig(noise_std=(0.01, 0.01, 0.01)))
    parts = [
        stream.push(drive.time_s[sl], drive.speed_mps[sl], drive.body_acc[sl])
        for sl in _chunks(len(drive), np.random.default_rng(3))
    ]
    est = RoadEstimate.concatenate(parts + [stream.finish()])
    assert est is not None and len(est) == 1 and est.distance_m[0] == 0.0  # only the start point
    assert np.all(np.isfinite(est.avg_m))


# --------------------------------------------------------------------------- parts
def test_noise_and_road_level_estimates():
    for iso_class, seed in (("B", 20010), ("E", 20011)):
        drive = _drive(70, iso_class, seed=seed, length_m=300)
        noise = estimate_noise_std(drive.body_acc, drive.rate_hz)
        np.testing.assert_allclose(noise, _true_noise(drive), rtol=0.1)
        gd = estimate_gd_n0(
            VEHICLE,
            drive.speed_mps,
            drive.body_acc,
            drive.rate_hz,
            noise,
            np.array([0, 1, 2]),
            60.0,
        )
        assert gd == pytest.approx(class_gd_n0(iso_class), rel=0.3)
    standing = _drive(50, "C", seed=20012, length_m=10, speed=0.0, duration_s=2.0)
    assert (
        estimate_gd_n0(
            VEHICLE,
            standing.speed_mps,
            standing.body_acc,
            1000.0,
            np.ones(3),
            np.array([0, 2]),
            60.0,
        )
        is None
    )


def test_model_reproduces_the_simulator():
    """The filter's discrete model (car, road grid, anti-alias states) predicts the simulator.

    It predicts the decimated accelerations of :func:`simulate_drive` when it is given the true
    road heights.
    """
    car = dataclasses.replace(VEHICLE, a_m=1.1, b_m=1.1)  # wheelbase on the road grid
    road = make_profile(class_gd_n0("C"), 200.0, dx_m=0.1, seed=20013)
    for kmh in (40.0, 120.0):
        drive = simulate_drive(car, road, kmh / 3.6, duration_s=2.5, start_m=road.x0_m + 2.2)
        decimator = _Decimator(5, 1e-3, 60.0, 3)
        _, measured, *_ = decimator.push(drive.body_acc_true)
        kf = _RoadKalman(car, KalmanConfig(use_roll=True), 5e-3, np.ones(3), 1e-3, 60.0)
        kf._initialise(0.0)
        x = np.zeros(kf.nv)
        x[:14] = drive.states[0] / kf.scale[:14]
        rs = kf.road_scale
        errors = []
        for k in range(1, len(measured)):

            def heights(j0: int, count: int) -> np.ndarray:
                left, right = road.at(drive.road_offset_m + (j0 + np.arange(count)) * kf.h)
                return np.concatenate([left, right]) / rs

            old = heights(kf.j0, kf.M)
            j_last = kf.j0 + kf.M - 1
            Phi, T, shift, GL, L = kf._transition(drive.distance_m[5 * k])
            x = Phi @ x + T @ old
            if shift.s:  # the new states' deviation from their predicted mean enters through G
                a = np.arange(1, shift.s + 1)
                left, right = road.at(drive.road_offset_m + (j_last + a) * kf.h)
                last_l, last_r = road.at(drive.road_offset_m + j_last * kf.h)
                w = np.concatenate([left - kf.rho**a * last_l, right - kf.rho**a * last_r]) / rs
                x = x + GL @ np.linalg.solve(L, w)
            if k > 20:
                errors.append(
                    (x[kf.meas_state] * kf.meas_scale - measured[k])
                    / drive.body_acc_true.std(axis=0)
                )
        assert np.sqrt(np.mean(np.square(errors))) < 0.02


# --------------------------------------------------------------------------- bad input
def test_bad_input_is_a_clear_user_error():
    est = KalmanRoadEstimator(VEHICLE, KalmanConfig(noise_std=(0.1, 0.1, 0.1)))
    t = np.arange(100) * 1e-3
    acc = np.zeros((100, 3))
    with pytest.raises(UserError, match="body_acc"):
        est.estimate(t, 10.0, acc[:, :2])
    with pytest.raises(UserError, match="speed_mps"):
        est.estimate(t, np.ones(99), acc)
    with pytest.raises(UserError, match="increasing"):
        est.estimate(t[::-1], 10.0, acc)
    with pytest.raises(UserError, match=">= 0"):
        est.estimate(t, -1.0, acc)
    with pytest.raises(UserError, match="non-finite"):
        est.estimate(np.r_[t[:-1], np.nan], 10.0, acc)
    est.push(t, 10.0, acc)
    with pytest.raises(UserError, match="goes back"):
        est.push(t, 10.0, acc)
    with pytest.raises(UserError, match="max_gap_s"):
        est.push(t + 5.0, 10.0, acc)
    with pytest.raises(UserError, match="noise"):
        KalmanRoadEstimator(VEHICLE).estimate(t, 10.0, np.full((100, 3), np.nan))


@pytest.mark.parametrize(
    "field, value",
    [
        ("rate_hz", 0.0),
        ("lag_m", -1.0),
        ("grid_dx_m", np.nan),
        ("noise_std", (1.0, 2.0)),
        ("use_roll", "yes"),
    ],
)
def test_bad_config_is_a_config_error(field: str, value):
    with pytest.raises(ConfigError, match=field):
        KalmanConfig(**{field: value})
