"""Identification that calibrates as it goes: the fitted car within 3 km, a clean handover.

One held-out 4.2 km drive of the `mix` car (mass +13 %, dampers 80 %, tyres 90 %), body layout at
400 Hz, 3 % noise, class C, the book car given; ``kalman`` (the model-based part every
car-following identifier shares; grnn-smoother adds its learned stage on top).
"""

from __future__ import annotations

from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np
import pytest

from road_id.calibration import calibrate
from road_id.calibration.compare import response_error
from road_id.calibration.parameters import scaled_vehicle
from road_id.errors import UserError
from road_id.evaluation.scoring import score_estimate
from road_id.identification import dataset, registry
from road_id.identification.calibrating_stream import (
    FOLLOW_THE_CAR,
    HANDOVER_M,
    CalibratingIdentifier,
    identifier_on_car,
)
from road_id.identification.identify import identify_measurements
from road_id.identification.model_based import KalmanIdentifier
from road_id.identification.online import OnlineIdentifier
from road_id.identification.profile import DEFAULT_OUTPUT_DX_M, ProfileEstimate
from road_id.model.road import make_profile
from road_id.model.simulation import Drive, simulate_drive
from road_id.model.vehicle import load_vehicle
from road_id.signals import Measurements, from_drive

BOOK = load_vehicle()
RATE_HZ = 400.0
MIX = {"mass": 1.13, "damping_front": 0.8, "damping_rear": 0.8, "tyre": 0.9}
SEED = 910_021  # the calibration tests' held-out range, used by no other test
CHUNK = 100  # 0.25 s
LENGTH_M = 4200.0


@dataclass
class Live:
    drive: Drive
    m: Measurements
    stream: object
    parts: list[ProfileEstimate]
    switched_at_m: float  # front-axle distance when the first switch was decided
    status_at_3km: object  # the calibrator's
    car_at_3km: object  # the car in use


@pytest.fixture(scope="module")
def live() -> Live:
    u = 62.0 / 3.6
    road = make_profile(260e-6, LENGTH_M + 20.0, seed=SEED, x0_m=-10.0)
    drive = simulate_drive(
        scaled_vehicle(BOOK, MIX),
        road,
        u,
        duration_s=LENGTH_M / u,
        rate_hz=RATE_HZ,
        noise=0.03,
        seed=SEED,
        start_m=0.0,
    )
    m = from_drive(drive, use_roll=False)
    online = OnlineIdentifier(CalibratingIdentifier(KalmanIdentifier(BOOK), BOOK), RATE_HZ)
    stream = online.stream
    parts, switched, at_3km = [], None, None
    for i in range(0, len(m), CHUNK):
        s = slice(i, i + CHUNK)
        parts += online.push(m.time_s[s], m.speed_mps[s], m.body_acc[s], valid=m.valid[s])
        d = float(drive.distance_m[min(i + CHUNK, len(m)) - 1])
        if switched is None and stream.in_handover:
            switched = d
        if at_3km is None and d >= 3000.0:
            at_3km = (stream.status, stream.car)
    parts += online.flush()
    return Live(drive, m, stream, parts, switched, *at_3km)


def test_the_fitted_car_is_reached_within_3_km_as_offline(live):
    """The tolerances of the offline fit (issue 9): response within 5 %, truth in every interval.

    The first converged fit (at 1.1 km here) misses the truth's mass and dampers by more than
    its intervals, as a 95 % interval sometimes does; later refits move away from it and the car
    is switched again.
    """
    truth = scaled_vehicle(BOOK, MIX)
    assert live.switched_at_m is not None and live.switched_at_m <= 3000.0
    assert response_error(BOOK, truth) > 0.3  # the book car is far off
    cal = live.status_at_3km.calibration
    assert live.status_at_3km.converged
    assert response_error(cal.fitted, truth) <= 0.05
    for e in cal.estimates:
        assert e.low <= MIX[e.parameter.name] <= e.high, e
    assert response_error(live.car_at_3km, truth) <= 0.05  # the car identified on
    assert live.stream.switches >= 2


def test_each_grid_point_is_published_once_without_a_hole_at_the_handover(live):
    d = np.concatenate([p.distance_m for p in live.parts])
    steps = np.diff(d)
    assert np.all(steps > 0)  # nothing twice
    assert np.allclose(steps, DEFAULT_OUTPUT_DX_M, atol=1e-6)  # nothing lost
    # The end: a stream's latency (about 150 m here), more with a handover still under way
    # (the old stream never reaches the handover distance, the new one's start-up is not shown).
    assert d[0] < 10.0 and d[-1] > LENGTH_M - 300.0
    assert all(np.all(np.isfinite(p.avg_m)) for p in live.parts)


def test_after_the_handover_the_profile_is_the_fitted_cars_and_as_good_as_offline(live):
    m, drive = live.m, live.drive
    distance = dataset.front_axle_distance(m.time_s, m.speed_mps)
    est = ProfileEstimate.concatenate(live.parts)
    offline = identify_measurements(KalmanIdentifier(calibrate(BOOK, m).fitted), m)
    errors = []
    for e in (est, offline):  # the kilometre after the 3 km
        kilometre = e.subset((e.distance_m > 3000.0) & (e.distance_m <= 4000.0))
        score = score_estimate(kilometre, distance, drive.q[:, :2], (0.5, 30.0))["avg"]
        errors.append(score.relative_rms_error)
    assert errors[0] <= errors[1] + 0.01 and errors[0] <= 0.05, errors
    # Before the handover the book car's smoother: much worse on this car.
    before = est.subset(est.distance_m <= live.switched_at_m)
    book_error = score_estimate(before, distance, drive.q[:, :2], (0.5, 30.0))["avg"]
    assert book_error.relative_rms_error > 2 * errors[0]


def test_a_forced_switch_to_the_same_car_changes_nothing_beyond_the_start_up(live):
    """The handover distance covers the new stream's start-up: its output matches the old's."""
    m = live.m
    runs, handovers = [], None
    n = int(900.0 / (62.0 / 3.6) * RATE_HZ)
    switch_at = int(250.0 / (62.0 / 3.6) * RATE_HZ) // CHUNK * CHUNK
    for switch in (False, True):
        online = OnlineIdentifier(CalibratingIdentifier(KalmanIdentifier(BOOK), BOOK), RATE_HZ)
        parts = []
        for i in range(0, n, CHUNK):
            s = slice(i, i + CHUNK)
            if switch and i == switch_at:
                online.stream.switch_to(BOOK, {})
            parts += online.push(m.time_s[s], m.speed_mps[s], m.body_acc[s], valid=m.valid[s])
        runs.append(ProfileEstimate.concatenate(parts))
        handovers = online.stream.handovers_m
    plain, switched = runs
    assert handovers and abs(handovers[0] - HANDOVER_M - 250.0) < 5.0  # from the switch on
    # The new stream's blocks end elsewhere, so the last emitted points differ: compare before.
    end = min(plain.distance_m[-1], switched.distance_m[-1])
    assert end > 600.0
    plain = plain.subset(plain.distance_m <= end)
    switched = switched.subset(switched.distance_m <= end)
    assert np.allclose(plain.distance_m, switched.distance_m, rtol=0, atol=1e-6)
    after = plain.distance_m > handovers[0]
    diff = np.abs(plain.avg_m - switched.avg_m)
    assert np.all(diff[~after] == 0)  # the old stream up to the handover
    rms = np.std(plain.avg_m)
    assert 0 < np.max(diff[after]) <= 0.1 * rms  # the new stream after it: its start-up is over


def test_only_identifiers_with_a_car_model_can_follow_the_car():
    moved = identifier_on_car(KalmanIdentifier(BOOK), scaled_vehicle(BOOK, {"mass": 1.2}))
    assert moved.vehicle.mass_kg == pytest.approx(1.2 * BOOK.mass_kg)
    with pytest.raises(UserError, match="grnn is learned end to end"):
        CalibratingIdentifier(SimpleNamespace(name="grnn"), BOOK)
    assert set(FOLLOW_THE_CAR) <= set(registry.names())  # what the node lets calibrate


def test_offline_it_calibrates_on_the_record_and_identifies_on_the_fitted_car(live):
    n = int(1200.0 / (62.0 / 3.6) * RATE_HZ)
    lm = live.m
    m = Measurements(lm.time_s[:n], lm.speed_mps[:n], lm.body_acc[:n], False, lm.valid[:n])
    est = CalibratingIdentifier(KalmanIdentifier(BOOK), BOOK).estimate(m)
    fitted = calibrate(BOOK, m).fitted
    assert fitted.mass_kg > 1.05 * BOOK.mass_kg  # the payload is seen
    np.testing.assert_array_equal(est.avg_m, KalmanIdentifier(fitted).estimate(m).avg_m)


def test_a_reset_during_a_handover_completes_it_and_nothing_is_published_twice(live):
    m = live.m
    online = OnlineIdentifier(CalibratingIdentifier(KalmanIdentifier(BOOK), BOOK), RATE_HZ)
    n = int(500.0 / (62.0 / 3.6) * RATE_HZ) // CHUNK * CHUNK
    runs: list[list] = [[], []]
    for i in range(0, 2 * n, CHUNK):
        s = slice(i, i + CHUNK)
        if i == n // 2:
            online.stream.switch_to(scaled_vehicle(BOOK, MIX), {"mass": 1.13})
        if i == n:  # a long gap in the input: the identifier is reset
            assert online.stream.in_handover
            online.reset()
            assert not online.stream.in_handover and online.stream.scales == {"mass": 1.13}
        out = online.push(m.time_s[s], m.speed_mps[s], m.body_acc[s], valid=m.valid[s])
        runs[i >= n] += out
    # Distance restarts after a reset (no odometry here): each run is published once, in full.
    for run in runs:
        d = np.concatenate([p.distance_m for p in run])
        assert np.allclose(np.diff(d), DEFAULT_OUTPUT_DX_M, atol=1e-6) and d[0] < 10.0
        assert d[-1] > 250.0
