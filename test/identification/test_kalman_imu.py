"""The model-based smoother on an IMU's own channels.

Gyro rates as measured, any lever arm, rate and timing.

Every drive here is held out (seeds 500000 and up, never used while the estimator was built).
The IMU streams are made the way a real one arrives: the simulator samples the IMU at its
(jittered) time stamps with white noise of a fraction of each channel's RMS and some samples
dropped; ``signals.from_imu`` resamples them onto a uniform grid with a validity mask.
Accuracy: axle average, 0.5-30 m band, relative RMS error against the band-limited truth
read off the road itself (``road_id.evaluation.scoring.road_truth``; at the drive's own samples
a 100 Hz stream's truth was off by 4 %), 30 m trimmed at each end.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from road_id.errors import ConfigError, UserError
from road_id.evaluation.scoring import road_truth, score_estimate
from road_id.identification.kalman import (
    KalmanConfig,
    KalmanRoadEstimator,
    RoadEstimate,
    imu_input,
    vertical_specific_force,
)
from road_id.identification.kalman.antialias import Decimator, GapBridge
from road_id.identification.kalman.measurement import estimator_input, measured_rows
from road_id.identification.model_based import KalmanIdentifier
from road_id.model.iso8608 import class_gd_n0
from road_id.model.road import make_profile
from road_id.model.simulation import GRAVITY_MPS2, ImuModel, simulate_drive
from road_id.model.vehicle import N_DOF, PITCH, ROLL, load_vehicle, state_space
from road_id.signals import Measurements, from_drive

VEHICLE = load_vehicle()
BAND = (0.5, 30.0)


@dataclasses.dataclass
class ImuStream:
    measurements: Measurements  # uniform grid, with the IMU channels and the validity mask
    distance_m: np.ndarray  # truth: front-axle distance and front-track heights (every 0.01 m)
    q_front: np.ndarray


def _stream(
    kmh: float,
    iso_class: str,
    seed: int,
    *,
    length_m: float = 700.0,
    rate_hz: float = 1000.0,
    noise: float = 0.05,
    position=(0.0, 0.0, 0.0),
    jitter_s: float = 0.0,
    drop: float = 0.0,
    accel_bias=(0.0, 0.0, 0.0),
    gyro_bias=(0.0, 0.0, 0.0),
    lowpass_hz: float | None = None,
) -> ImuStream:
    """Make an IMU stream the way a real one arrives, through the project's own path.

    The simulator samples the IMU at its (jittered) stamps with noise and drops, and
    signals.from_imu resamples it onto the uniform grid with its validity mask.
    """
    u = kmh / 3.6
    margin = VEHICLE.wheelbase_m + 5.0
    road = make_profile(class_gd_n0(iso_class), length_m + 2 * margin, seed=seed, x0_m=-margin)
    drive = simulate_drive(
        VEHICLE,
        road,
        u,
        duration_s=length_m / u,
        rate_hz=rate_hz,
        noise=noise,
        seed=seed,
        start_m=0.0,
        imu=ImuModel(
            position_m=tuple(position),
            accel_bias_mps2=accel_bias,
            gyro_bias_radps=gyro_bias,
            lowpass_hz=lowpass_hz,
        ),
        jitter_s=jitter_s,
        drop_fraction=drop,
    )
    m = from_drive(drive, source="imu", use_roll=True)
    return ImuStream(m, *road_truth(drive))


def _error(s: ImuStream, use_roll: bool = False, sensor_lowpass_hz: float | None = None) -> float:
    # The IMU's own low-pass is the vehicle's (YAML imu.lowpass_hz); the identifier models it.
    car = dataclasses.replace(VEHICLE, imu_lowpass_hz=sensor_lowpass_hz)
    est = KalmanIdentifier(car, use_roll, BAND).estimate(s.measurements)
    return score_estimate(est, s.distance_m, s.q_front, BAND)["avg"].relative_rms_error


# --------------------------------------------------------------------------- acceptance
@pytest.mark.parametrize(
    "kmh, iso_class, seed", [(65.0, "B", 500011), (80.0, "C", 500012), (105.0, "D", 500013)]
)
def test_1khz_imu_at_the_centroid(kmh, iso_class, seed):
    assert _error(_stream(kmh, iso_class, seed)) <= 0.03


def test_100hz_imu():
    """An IMU that samples without a low-pass (what lies above 50 Hz aliases in).

    0.036 here; 0.032-0.041 on six other drives (docs/identifiers/kalman.md).
    """
    assert _error(_stream(50.0, "D", 500021, rate_hz=100.0)) <= 0.04


def test_100hz_imu_with_its_own_low_pass():
    """A 100 Hz IMU that low-passes at 40 Hz before it outputs, as MEMS parts do.

    Modelled (the vehicle's ``imu.lowpass_hz``, ``KalmanConfig.sensor_lowpass_hz``) it meets
    the target; taken for instantaneous samples, its lag wrecks the estimate (0.25).
    """
    s = _stream(50.0, "D", 500022, rate_hz=100.0, lowpass_hz=40.0)
    assert _error(s, sensor_lowpass_hz=40.0) <= 0.04
    assert _error(s) > 0.1


def test_400hz_jittered_dropped_and_off_the_centroid():
    s = _stream(
        70.0, "C", 500031, rate_hz=401.3, jitter_s=2e-4, drop=0.01, position=(0.6, 0.3, 0.25)
    )
    gaps = s.measurements.gaps  # the drops are there: single ones bridged and counted
    assert gaps.bridged_gaps > 50 and np.mean(~s.measurements.valid) < 0.03
    assert _error(s) <= 0.04


def test_sensor_bias_is_estimated():
    """A constant accelerometer and gyro offset (a cheap MEMS part) is told from the road."""
    s = _stream(80.0, "C", 500042, accel_bias=(0.0, 0.0, 0.15), gyro_bias=(0.01, -0.01, 0.0))
    assert _error(s) <= 0.03


def test_gyro_rates_beat_their_derivative():
    """Same drive, same identifier: the IMU's channels as measured against derived ones.

    The IMU's channels used as measured against the body accelerations signals.py derives from
    them (differentiated gyro).
    """
    gyro = _stream(90.0, "C", 500041)
    derived = dataclasses.replace(
        gyro, measurements=dataclasses.replace(gyro.measurements, imu=None)
    )
    e_gyro, e_derived = _error(gyro), _error(derived)
    assert e_gyro < 0.75 * e_derived


# --------------------------------------------------------------------------- measurement model
def test_measurement_rows_follow_rep103():
    """Vertical acceleration at (x, y): z5'' + y z6'' - x z7''; rates are the velocity states."""
    ss = state_space(VEHICLE)
    body = measured_rows(ss.A, None)
    rows = measured_rows(ss.A, (0.6, 0.3, 0.25))
    np.testing.assert_allclose(rows[0], body[0] + 0.3 * body[1] - 0.6 * body[2])
    assert rows[1, N_DOF + ROLL] == 1.0 and rows[2, N_DOF + PITCH] == 1.0
    assert np.count_nonzero(rows[1:]) == 2


def test_model_matches_the_simulated_imu_at_a_lever_arm():
    """The simulator's specific force at the lever arm and its gyro rates, from its states.

    Predicted from the simulator's states by the estimator's measurement rows (independent code
    paths).
    """
    arm = (0.6, 0.3, 0.25)
    road = make_profile(class_gd_n0("C"), 200.0, seed=500051)
    drive = simulate_drive(VEHICLE, road, 20.0, duration_s=5.0, imu=ImuModel(position_m=arm))
    predicted = drive.states @ measured_rows(state_space(VEHICLE).A, arm).T
    measured = imu_input(drive.specific_force, drive.gyro, np.array(arm))
    measured[:, 0] -= GRAVITY_MPS2
    # The simulator leaves out the quadratic terms the estimator takes off, and the estimator
    # the second-order tilt of gravity: both far below a sensor's noise.
    error = np.abs(predicted - measured).max(axis=0) / np.sqrt(np.mean(measured**2, axis=0))
    assert np.all(error < 0.01)


def test_the_simulated_imu_low_pass_is_the_one_the_estimator_models():
    """A 100 Hz IMU with its own 40 Hz low-pass against the estimator's filter of a 1 kHz drive.

    Independent code paths: scipy's analog Butterworth discretised by ``cont2discrete`` in the
    simulator, :func:`antialias_analog` by the estimator's own first-order hold.
    """
    road = make_profile(class_gd_n0("C"), 200.0, seed=500052, x0_m=-5.0)
    kw = dict(duration_s=5.0, noise=0.0, start_m=0.0)
    slow = simulate_drive(VEHICLE, road, 20.0, rate_hz=100.0, imu=ImuModel(lowpass_hz=40.0), **kw)
    fast = simulate_drive(VEHICLE, road, 20.0, rate_hz=1000.0, **kw)
    x = (
        np.column_stack([fast.specific_force, fast.gyro])
        - fast.specific_force[0, 2] * np.eye(6)[2]
    )
    _, filtered, _, _ = Decimator(10, 1e-3, 40.0, 6).push(x)
    got = (
        np.column_stack([slow.specific_force, slow.gyro])
        - slow.specific_force[0, 2] * np.eye(6)[2]
    )
    # The simulator's filter starts settled on the first sample, the estimator's from zero.
    settled = slice(50, None)
    np.testing.assert_allclose(
        got[settled], filtered[settled], rtol=0, atol=1e-9 * np.abs(filtered).max()
    )


def test_the_vehicle_yaml_low_pass_reaches_the_simulator_and_the_smoother():
    car = dataclasses.replace(VEHICLE, imu_lowpass_hz=40.0)
    road = make_profile(class_gd_n0("C"), 200.0, seed=500053, x0_m=-5.0)
    kw = dict(duration_s=3.0, rate_hz=100.0, start_m=0.0)
    own = simulate_drive(car, road, 20.0, **kw)
    given = simulate_drive(VEHICLE, road, 20.0, imu=ImuModel(lowpass_hz=40.0), **kw)
    np.testing.assert_array_equal(own.specific_force, given.specific_force)
    assert not np.array_equal(own.gyro, simulate_drive(VEHICLE, road, 20.0, **kw).gyro)
    identifier = KalmanIdentifier(car)
    assert identifier.config.sensor_lowpass_hz == 40.0
    m = from_drive(own, source="imu")
    _, config, _ = estimator_input(m, False, identifier.config)
    assert config.sensor_lowpass_hz == 40.0
    body = dataclasses.replace(m, imu=None)  # body accelerations: not the IMU's samples
    assert estimator_input(body, False, identifier.config)[1].sensor_lowpass_hz is None


def test_quadratic_lever_arm_terms():
    f = np.array([[0.0, 0.0, 9.8]])
    w = np.array([[0.2, 0.1, 0.5]])
    x, y, z = 1.0, 0.5, 0.25
    expected = 9.8 - (0.5 * (0.2 * x + 0.1 * y) - z * (0.2**2 + 0.1**2))
    assert vertical_specific_force(f, w, np.array([x, y, z]))[0] == pytest.approx(expected)
    no_yaw = np.array([[0.2, 0.1, np.nan]])  # an unmeasured rate counts as zero
    assert vertical_specific_force(f, no_yaw, np.array([x, y, z]))[0] == pytest.approx(
        9.8 + z * (0.2**2 + 0.1**2)
    )


# --------------------------------------------------------------------------- timing and gaps
def test_masked_samples_are_skipped_and_long_gaps_flagged():
    s = _stream(60.0, "C", 500061, length_m=400.0, rate_hz=500.0)
    m = s.measurements
    ch = imu_input(m.imu.specific_force_mps2, m.imu.gyro_radps, m.imu.position_m)
    config = KalmanConfig(use_roll=True, imu_position_m=(0.0, 0.0, 0.0))
    clean = KalmanRoadEstimator(VEHICLE, config).estimate(m.time_s, m.speed_mps, ch)
    n, rate = m.time_s.size, m.rate_hz
    g0 = int(0.6 * n)
    gap = slice(g0, g0 + int(round(0.2 * rate)))  # 0.2 s masked: time update only
    short = [int(0.3 * n), int(0.3 * n) + 1, int(0.85 * n)]  # a few samples: bridged
    masked = ch.copy()
    masked[gap] = np.nan
    masked[short] = np.nan
    stream = KalmanRoadEstimator(VEHICLE, config)
    parts = [
        stream.push(m.time_s[i : i + 333], m.speed_mps[i : i + 333], masked[i : i + 333])
        for i in range(0, m.time_s.size, 333)
    ]
    est = RoadEstimate.concatenate(parts + [stream.finish()])
    assert stream.n_bridged_samples == 3 and stream.n_missing_samples == gap.stop - gap.start + 3
    for field in dataclasses.fields(RoadEstimate):
        assert np.all(np.isfinite(getattr(est, field.name).astype(float)))
    d = m.speed_mps[0] * m.time_s[[gap.start, gap.stop - 1]]  # constant speed
    inside = (est.distance_m >= d[0]) & (est.distance_m <= d[1])
    assert inside.any() and est.missing[inside].all()
    assert est.missing.mean() < 0.05
    ok = ~est.missing & (est.distance_m > 30.0) & (est.distance_m < est.distance_m[-1] - 30.0)
    # Away from the long gap the estimate is the clean one's within a fraction of its error.
    far = ok & (np.abs(est.distance_m - 0.5 * (d[0] + d[1])) > 40.0)
    assert np.std(est.avg_m[far] - clean.avg_m[far]) < 0.05 * np.std(clean.avg_m[far])


def test_imu_streaming_equals_offline():
    """Given priors, chunks of any size give the whole-record numbers.

    Bridged samples, skipped ones and the bias states included.
    """
    s = _stream(
        80.0, "C", 500091, length_m=250.0, drop=0.01, jitter_s=1e-4, position=(-1.2, 0.4, 0.3)
    )
    m = s.measurements
    ch = imu_input(m.imu.specific_force_mps2, m.imu.gyro_radps, m.imu.position_m)
    ch[~m.valid] = np.nan
    ch[5000:5050] = np.nan
    # The resampler bridges the stream's own drops upstream; single missing samples here are
    # bridged inside the estimator.
    ch[np.arange(1000, 4000, 50)] = np.nan
    config = KalmanConfig(
        use_roll=True,
        imu_position_m=(-1.2, 0.4, 0.3),
        estimate_gd=False,
        noise_std=(0.05, 0.004, 0.002),
    )
    offline = KalmanRoadEstimator(VEHICLE, config).estimate(m.time_s, m.speed_mps, ch)
    stream = KalmanRoadEstimator(VEHICLE, config)
    edges = np.unique(
        np.r_[0, np.sort(np.random.default_rng(7).integers(1, ch.shape[0], 40)), ch.shape[0]]
    )
    parts = [
        stream.push(m.time_s[a:b], m.speed_mps[a:b], ch[a:b])
        for a, b in zip(edges[:-1], edges[1:])
    ]
    online = RoadEstimate.concatenate(parts + [stream.finish()])
    assert stream.n_bridged_samples > 50
    for field in ("distance_m", "left_m", "right_m", "avg_m", "sigma_avg_m", "missing"):
        np.testing.assert_allclose(
            getattr(online, field).astype(float),
            getattr(offline, field).astype(float),
            rtol=0,
            atol=1e-9,
        )


def test_gap_bridge_is_chunk_invariant():
    rng = np.random.default_rng(500071)
    x = np.cumsum(rng.standard_normal((3000, 3)), axis=0)
    x[[10, 11, 700, 1500, 1501, 1502]] = np.nan
    x[2000:2010, 1] = np.nan
    x[2995:, 0] = np.nan
    whole = GapBridge(4, 3, 500)
    a = [whole.push(x), whole.flush()]
    chunked = GapBridge(4, 3, 500)
    b = [chunked.push(x[i : i + 37]) for i in range(0, 3000, 37)] + [chunked.flush()]
    for k in (0, 1):
        ra, rb = np.vstack([p[k] for p in a]), np.vstack([p[k] for p in b])
        np.testing.assert_array_equal(ra, rb)
    rows = np.vstack([p[0] for p in a])
    assert whole.n_bridged == 6
    assert np.all(np.isnan(rows[2000:2010, 1])) and np.all(np.isnan(rows[2995:, 0]))
    assert np.isfinite(rows[1500:1503]).all()


def test_rates_from_100hz_to_4khz_run():
    for rate in (100.0, 250.0, 4000.0):
        s = _stream(70.0, "C", 500081 + int(rate), length_m=250.0, rate_hz=rate)
        body = dataclasses.replace(s.measurements, imu=None)  # and the body layout too
        for m in (s.measurements, body):
            est = KalmanIdentifier(VEHICLE, False, BAND).estimate(m)
            assert len(est) > 1000 and np.all(np.isfinite(est.avg_m))
        m = s.measurements
        expected = m.rate_hz / max(1, round(m.rate_hz / 200.0))  # the resampler's grid, decimated
        config = KalmanConfig(
            imu_position_m=(0.0, 0.0, 0.0), noise_std=(0.1, 0.01, 0.01), estimate_gd=False
        )
        estimator = KalmanRoadEstimator(VEHICLE, config)
        ch = imu_input(m.imu.specific_force_mps2, m.imu.gyro_radps, m.imu.position_m)
        estimator.push(m.time_s[:100], m.speed_mps[:100], ch[:100])
        assert estimator.internal_rate_hz == pytest.approx(expected, rel=1e-6)


# --------------------------------------------------------------------------- bad input
@pytest.mark.parametrize("arm", [(10.0, 0.0, 0.0), (0.0, np.nan, 0.0), (0.1, 0.2)])
def test_bad_lever_arm_is_a_config_error(arm):
    with pytest.raises(ConfigError, match="imu_position_m"):
        KalmanConfig(imu_position_m=arm)


def test_wrong_imu_shape_is_a_user_error():
    est = KalmanRoadEstimator(VEHICLE, KalmanConfig(imu_position_m=(0.0, 0.0, 0.0)))
    with pytest.raises(UserError, match="IMU channels"):
        est.estimate(np.arange(100) * 1e-3, 10.0, np.zeros((100, 2)))


def main() -> None:
    """Print the figures behind the bounds above (docs/identifiers/kalman.md)."""
    cases = [
        ("1 kHz, centroid, 65 km/h, class B", dict(kmh=65.0, iso_class="B", seed=500011)),
        ("1 kHz, centroid, 80 km/h, class C", dict(kmh=80.0, iso_class="C", seed=500012)),
        ("1 kHz, centroid, 105 km/h, class D", dict(kmh=105.0, iso_class="D", seed=500013)),
        (
            "100 Hz, centroid, 50 km/h, class D",
            dict(kmh=50.0, iso_class="D", seed=500021, rate_hz=100.0),
        ),
        (
            "100 Hz, its own 40 Hz low-pass (not modelled here), centroid, 50 km/h, class D",
            dict(kmh=50.0, iso_class="D", seed=500022, rate_hz=100.0, lowpass_hz=40.0),
        ),
        (
            "401.3 Hz, 0.2 ms jitter, 1 % dropped, IMU at (0.6, 0.3, 0.25) m, 70 km/h, class C",
            dict(
                kmh=70.0,
                iso_class="C",
                seed=500031,
                rate_hz=401.3,
                jitter_s=2e-4,
                drop=0.01,
                position=(0.6, 0.3, 0.25),
            ),
        ),
        ("1 kHz, centroid, 90 km/h, class C", dict(kmh=90.0, iso_class="C", seed=500041)),
    ]
    for label, kwargs in cases:
        s = _stream(**kwargs)
        derived = dataclasses.replace(
            s, measurements=dataclasses.replace(s.measurements, imu=None)
        )
        modelled = ""
        if kwargs.get("lowpass_hz"):
            lp = kwargs["lowpass_hz"]
            modelled = f", gyro as measured with the low-pass modelled {_error(s, False, lp):.4f}"
        print(
            f"{label}: gyro as measured {_error(s):.4f}, "
            f"differentiated gyro {_error(derived):.4f}{modelled}",
            flush=True,
        )


if __name__ == "__main__":
    main()
