"""Live equals offline on a real IMU's stream: odd rate, jitter, drops, the IMU off the centroid.

The node's path (:class:`~road_id.streaming.ImuStreamConverter` ->
:class:`~road_id.identification.online.OnlineIdentifier`, chunks of any size, the converter's
validity and the IMU's own channels passed on) must give the profile that
:func:`~road_id.identification.identify.identify_measurements` gives for
:func:`~road_id.signals.from_imu` of the whole record, for a learned and the model-based method.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from road_id.identification.identify import identify_measurements
from road_id.identification.kalman import KalmanRoadEstimator, estimator_input
from road_id.identification.learned import LearnedIdentifier
from road_id.identification.model_based import BAND_MARGIN_M, KalmanIdentifier, native_rate
from road_id.identification.online import OnlineIdentifier
from road_id.identification.training import HELDOUT_SEED_BASE, TrainingSpec, train
from road_id.model.iso8608 import class_gd_n0
from road_id.model.road import make_profile
from road_id.model.simulation import simulate_drive
from road_id.signals import from_imu
from road_id.streaming import ImuStreamConverter

LEVER_ARM_M = (0.6, 0.3, 0.25)
RATE_HZ = 401.3


@pytest.fixture(scope="module")
def offset_car(micro_car):
    return dataclasses.replace(micro_car, imu_position_m=LEVER_ARM_M)


def _drive(vehicle, kmh: float, iso_class: str, rate_hz: float, seed: int, length_m: float):
    """Simulate a drive with 0.2 ms stamp jitter and 1 % of the samples dropped (a real IMU)."""
    u = kmh / 3.6
    margin = vehicle.wheelbase_m + 5.0
    road = make_profile(class_gd_n0(iso_class), length_m + 2 * margin, seed=seed, x0_m=-margin)
    return simulate_drive(
        vehicle,
        road,
        u,
        duration_s=length_m / u,
        rate_hz=rate_hz,
        noise=0.04,
        seed=seed,
        start_m=0.0,
        jitter_s=2e-4,
        drop_fraction=0.01,
    )


@pytest.fixture(scope="module")
def lossy_drive(offset_car):
    """~600 m at 70 km/h on class C at 401.3 Hz, the IMU 0.6 / 0.3 / 0.25 m off the centroid."""
    return _drive(offset_car, 70.0, "C", RATE_HZ, HELDOUT_SEED_BASE + 87_000, 600.0)


def _offline(identifier, drive, pose, rate_hz=RATE_HZ):
    m = from_imu(
        drive.time_s,
        drive.speed_mps,
        drive.specific_force,
        drive.gyro,
        pose=pose,
        input_rate_hz=rate_hz,
    )
    return identify_measurements(identifier, m)


def _live(identifier, drive, pose, rate_hz=RATE_HZ):
    """Run the node's path over chunks of 1 to 40 samples; return (distance, axle average)."""
    conv = ImuStreamConverter(rate_hz, pose=pose, use_roll=True)
    online = OnlineIdentifier(identifier, rate_hz)
    sizes = np.random.default_rng(7).integers(1, 41, size=len(drive))
    edges = np.concatenate([[0], np.cumsum(sizes)])
    parts = []
    for a, b in zip(edges[:-1], edges[1:]):
        if a >= len(drive):
            break
        chunk = conv.push(
            drive.time_s[a:b], drive.speed_mps[a:b], drive.specific_force[a:b], drive.gyro[a:b]
        )
        if len(chunk):
            parts += online.push(
                chunk.time_s,
                chunk.speed_mps,
                chunk.body_acc,
                distance_start_m=0.0,
                valid=chunk.valid,
                imu=chunk.imu,
            )
    parts += online.flush()
    assert online.stats.invalid > 0  # the drops reach the identifier as invalid samples
    return (
        np.concatenate([p.distance_m for p in parts]),
        np.concatenate([p.avg_m for p in parts]),
    )


END_M = BAND_MARGIN_M  # the record's last stretch: its band-pass edge sees the window


def _compare(identifier, drive, pose, rate_hz=RATE_HZ) -> tuple[float, float]:
    """(relative RMS difference live vs offline, share of the offline profile covered live).

    The difference is taken up to :data:`END_M` before the record's end. The live stream
    flushes that last stretch too, band-limited over its buffer rather than the whole record:
    it is checked on its own, more loosely.
    """
    offline = _offline(identifier, drive, pose, rate_hz)
    d, avg = _live(identifier, drive, pose, rate_hz)
    assert np.all(np.diff(d) > 0) and np.all(np.isfinite(avg))
    inside = (d >= offline.distance_m[0]) & (d <= offline.distance_m[-1])
    assert inside.mean() > 0.98
    ref = np.interp(d[inside], offline.distance_m, offline.avg_m)
    body = d[inside] <= offline.distance_m[-1] - END_M
    diff = avg[inside] - ref
    rel = float(np.sqrt(np.mean(diff[body] ** 2) / np.mean(ref[body] ** 2)))
    if (~body).any():  # the flushed end: the same road, within its edge effect
        end = float(np.sqrt(np.mean(diff[~body] ** 2) / np.mean(ref[~body] ** 2)))
        assert end < 0.3, f"the last {END_M:g} m differ from offline by {end:.3f}"
    span = offline.distance_m[-1] - offline.distance_m[0]
    return rel, float((d[inside][-1] - d[inside][0]) / span)


def test_learned_live_equals_offline(offset_car, lossy_drive):
    spec = TrainingSpec(
        method="ridge", speeds_kmh=(65.0, 75.0), classes=("C",), length_m=400.0, source="imu"
    )
    identifier = LearnedIdentifier(train(offset_car, spec))
    rel, covered = _compare(identifier, lossy_drive, offset_car.imu_pose)
    print(f"ridge live vs offline: relative RMS difference {rel:.2e}, covered {covered:.3f}")
    assert rel < 1e-3 and covered > 0.9


def _kalman_differences(vehicle, drive, rate_hz) -> tuple[float, float, float]:
    """Live vs offline with priors estimated, then with the offline priors given to both."""
    identifier = KalmanIdentifier(vehicle)
    estimated, covered = _compare(identifier, drive, vehicle.imu_pose, rate_hz)
    m = from_imu(
        drive.time_s,
        drive.speed_mps,
        drive.specific_force,
        drive.gyro,
        pose=vehicle.imu_pose,
        input_rate_hz=rate_hz,
    )
    channels, config, _ = estimator_input(native_rate(m), False, identifier.config)
    whole = KalmanRoadEstimator(vehicle, config)
    whole.estimate(native_rate(m).time_s, native_rate(m).speed_mps, channels)
    identifier.config = dataclasses.replace(
        identifier.config,
        noise_std=tuple(float(v) for v in whole.last_noise_std),
        gd_n0_m3=float(whole.last_gd_n0_m3),
        estimate_gd=False,
    )
    given, _ = _compare(identifier, drive, vehicle.imu_pose, rate_hz)
    print(
        f"kalman at {rate_hz:g} Hz, live vs offline: relative RMS difference {given:.2e} with "
        f"the same priors, {estimated:.2e} with estimated ones; covered {covered:.3f}"
    )
    return given, estimated, covered


def test_kalman_live_equals_offline(offset_car, lossy_drive):
    """The smoother gets the IMU's channels at its lever arm, live as offline.

    With the same priors (sensor noise, road level) given, and with priors estimated from the
    data (both read them from the record's first ``init_window_s``, see ``KalmanConfig``).
    """
    given, estimated, covered = _kalman_differences(offset_car, lossy_drive, RATE_HZ)
    assert covered > 0.8  # the stream flushes the smoother's lag; the band margin stays
    assert given < 1e-3
    assert estimated < 1e-3


def test_kalman_live_takes_a_slow_imu_at_its_own_rate_as_offline(micro_car):
    """A 100 Hz IMU arrives on the 200 Hz grid: live as offline, every other sample is taken.

    Without that the two differ by about 4 % of the estimate.
    """
    drive = _drive(micro_car, 50.0, "D", 100.0, HELDOUT_SEED_BASE + 87_100, 500.0)
    given, estimated, covered = _kalman_differences(micro_car, drive, 100.0)
    assert covered > 0.8
    assert given < 1e-3
    assert estimated < 1e-3
