"""The resampler under every input (rates, jitter, drops, gaps, bad stamps); the IMU conversion."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy import signal

from road_id.errors import ConfigError, UserError
from road_id.model.iso8608 import class_gd_n0
from road_id.model.road import make_profile
from road_id.model.simulation import simulate_drive
from road_id.model.vehicle import ImuPose, vehicle_from_dict
from road_id.resampling import (
    GRID_BASE_HZ,
    MAX_BRIDGED_SAMPLES,
    StreamingResampler,
    grid_rate_hz,
    resample,
)
from road_id.signals import from_body, from_drive, from_imu
from road_id.streaming import BodyStreamConverter, ImuStreamConverter, StreamingImuConverter


def _signal(t: np.ndarray, f2: float = 17.0) -> np.ndarray:
    """Two tones in the passband (17 Hz: a 0.5 m road wave at 30 km/h), and a constant."""
    return np.column_stack(
        [np.sin(2 * np.pi * 3.0 * t) + 0.3 * np.sin(2 * np.pi * f2 * t + 1.0), 9.80665 + 0.0 * t]
    )


def _stamps(
    rate: float, seconds: float, jitter: float = 0.0, drop: float = 0.0, seed: int = 0
) -> np.ndarray:
    rng = np.random.default_rng(seed)
    t = np.arange(int(seconds * rate)) / rate + 0.123
    t = t + np.clip(rng.standard_normal(t.size) * jitter, -0.4 / rate, 0.4 / rate)
    keep = rng.random(t.size) >= drop
    keep[[0, -1]] = True
    return t[keep]


@pytest.mark.parametrize("rate", [994.7, 1001.7, 832.0, 500.0, 397.0, 100.0, 50.0, 4000.0])
def test_any_rate_lands_on_a_grid_the_identifiers_accept(rate):
    t = _stamps(rate, 8.0)
    f2 = min(17.0, rate / 6)
    r = resample(t, _signal(t, f2))
    assert r.rate_hz == grid_rate_hz(rate) and r.rate_hz % GRID_BASE_HZ == 0
    np.testing.assert_allclose(np.diff(r.time_s), 1.0 / r.rate_hz, rtol=1e-9)
    assert r.valid.mean() > 0.9 and np.all(np.isfinite(r.values))
    truth = _signal(r.time_s, f2)
    err = np.abs(r.values[r.valid] - truth[r.valid]).max(axis=0)
    # The tones pass unchanged at any rate (the grid points fall between the samples).
    assert err[0] < 2e-4, err
    assert err[1] < 1e-9, err  # a constant is exact (normalised kernel)


def _gain(rate: float, frac: float, seconds: float = 10.0) -> complex:
    """Complex gain of the resampler for a tone of ``frac * rate`` on regular stamps."""
    t = _stamps(rate, seconds)
    f = frac * rate
    r = resample(t, np.sin(2 * np.pi * f * t)[:, None], input_rate_hz=rate)
    g = r.time_s[r.valid]
    basis = np.column_stack([np.sin(2 * np.pi * f * g), np.cos(2 * np.pi * f * g)])
    (a, b), *_ = np.linalg.lstsq(basis, r.values[r.valid, 0], rcond=None)
    return complex(a, b)


@pytest.mark.parametrize("rate", [100.0, 397.0])
@pytest.mark.parametrize("frac", [0.1, 0.2, 0.3])
def test_the_passband_is_flat_whatever_the_input_rate(rate, frac):
    # 100 Hz lands on a 200 Hz grid, 397 Hz on a 400 Hz one: the grid points fall between the
    # samples, where an interpolator through the samples alone droops (-11 % at 0.3 x 100 Hz).
    gain = _gain(rate, frac)
    assert abs(abs(gain) - 1.0) < 0.01 and abs(gain.imag) < 0.01, gain


@pytest.mark.parametrize("rate", [300.0, 500.0])
def test_a_faster_input_than_its_grid_is_band_limited_below_the_grid_nyquist(rate):
    grid = grid_rate_hz(rate)
    assert grid < rate
    assert abs(abs(_gain(rate, 0.25 * grid / rate)) - 1.0) < 0.01  # passband of the grid
    assert abs(_gain(rate, 0.55 * grid / rate)) < 1e-3  # would alias onto 0.45 of the grid


@pytest.mark.parametrize(
    "rate, jitter, drop",
    [(400.0, 2e-4, 0.0), (400.0, 2e-4, 0.01), (1000.0, 1e-4, 0.05), (100.0, 1e-3, 0.01)],
)
def test_jitter_and_dropped_samples_are_taken_as_they_come(rate, jitter, drop):
    t = _stamps(rate, 6.0, jitter, drop, seed=3)
    r = resample(t, _signal(t), input_rate_hz=rate)
    missing = int(round(6.0 * rate)) - t.size
    # Drops are bridged and counted (a jittered neighbour may shift the count of a run by one).
    assert abs(r.gaps.bridged_samples - missing) <= 0.02 * missing and not r.gaps.long_gaps
    assert r.valid.mean() > 0.9
    err = np.abs(r.values[r.valid, 0] - _signal(r.time_s)[r.valid, 0]).max()
    assert err < (0.05 if rate < 200 else 3e-3), (
        err
    )  # 17 Hz across a dropped 100 Hz sample: the cubic's limit


def test_a_long_gap_is_masked_never_filled():
    rate = 400.0
    t = _stamps(rate, 6.0)
    gap = (t > 3.0) & (t < 3.0 + (MAX_BRIDGED_SAMPLES + 3) / rate)
    t = t[~gap]
    r = resample(t, _signal(t))
    assert len(r.gaps.long_gaps) == 1 and r.gaps.bridged_gaps == 0
    a, b = r.gaps.long_gaps[0]
    inside = (r.time_s > a) & (r.time_s < b)
    assert inside.any() and not r.valid[inside].any()
    near = np.abs(r.time_s - 0.5 * (a + b)) < 0.5
    assert r.valid[near].mean() > 0.8  # only the kernel's reach around the gap is lost
    assert any("no estimate across it" in w for w in r.gaps.warnings())


def test_nan_speeds_are_a_warned_hole_and_do_not_shift_later_distances():
    # Issue 11: NaN speeds were integrated as 0, so every later distance lost what the car drove
    # meanwhile (33 m after 2 s at 60 km/h), with no warning naming the speed.
    from road_id.series import trapezoid_distance

    t = _stamps(1000.0, 10.0)
    u = 15.0 + 0.2 * t  # gently accelerating
    holed = np.where((t > 4.0) & (t < 6.0), np.nan, u)
    acc = _signal(t)
    m = from_body(t, holed, acc[:, 0], acc[:, 0])
    clean = from_body(t, u, acc[:, 0], acc[:, 0])
    assert np.all(np.isfinite(m.speed_mps))
    np.testing.assert_allclose(m.speed_mps, clean.speed_mps, atol=1e-9)  # linear: exact
    d = trapezoid_distance(m.time_s, m.speed_mps)
    assert abs(d[-1] - trapezoid_distance(clean.time_s, clean.speed_mps)[-1]) < 1e-6
    stood = np.where((m.time_s > 4.0) & (m.time_s < 6.0), 0.0, clean.speed_mps)
    assert d[-1] - trapezoid_distance(m.time_s, stood)[-1] > 30.0  # the 2 s were driven
    inside = (m.time_s > 4.01) & (m.time_s < 5.99)
    assert not m.valid[inside].any()  # masked: no road is invented there
    assert m.valid[(m.time_s > 1.0) & (m.time_s < 3.5)].all()
    assert m.gaps.held_nonfinite == int(np.isnan(holed).sum())
    warned = [w for w in m.gaps.warnings() if "NaN/Inf speed" in w]
    assert warned and "longest run 2.0" in warned[0]
    # Live: the last finite speed is held (the next one is not known yet), never 0.
    stream = StreamingResampler(1000.0, 1, n_held=1)
    held = np.concatenate(
        [
            stream.push(c, _signal(c)[:, :1], held=h[:, None]).held[:, 0]
            for c, h in zip(np.array_split(t, 7), np.array_split(holed, 7))
        ]
    )
    assert np.all(held > 14.9) and stream.gaps.held_nonfinite == int(np.isnan(holed).sum())


@pytest.mark.parametrize("last", [1e300, 1e7])
def test_a_stamp_off_by_years_is_a_clear_error_not_a_giant_grid(last):
    # Found by test/io/test_loader_properties.py: one stamp of 1e300 s made resample allocate
    # the grid across it (6 GB and counting) instead of saying which stamp is wrong.
    t = np.arange(400) / 200.0
    t[-1] = last
    with pytest.raises(UserError, match="after sample 399 is too long to lay on one grid"):
        resample(t, _signal(t))
    t = np.concatenate([t[:200], t[200:399] + 600.0])  # a 10 min pause is a masked gap
    r = resample(t, _signal(t))
    assert len(r.gaps.long_gaps) == 1 and not r.valid[(r.time_s > 2.0) & (r.time_s < 600)].any()


def test_a_bad_value_masks_only_the_kernel_around_it():
    t = _stamps(1000.0, 3.0)
    x = _signal(t)
    x[1500, 0] = np.nan
    r = resample(t, x)
    bad_t = t[1500]
    assert np.all(np.isfinite(r.values))
    assert not r.valid[np.abs(r.time_s - bad_t) < 1e-3].any()
    assert r.valid[np.abs(r.time_s - bad_t) > 0.05].mean() > 0.98
    assert r.gaps.invalid_samples == 1


@pytest.mark.parametrize(
    "times, message",
    [
        (np.arange(300) / 30.0, "30.0 Hz is below the 50 Hz"),
        (np.concatenate([np.arange(100), np.arange(99, 200)]) / 400.0, "go backwards or repeat"),
        (np.concatenate([np.arange(100), np.arange(90, 200)]) / 400.0, "go backwards or repeat"),
    ],
)
def test_bad_stamps_are_a_clear_error(times, message):
    with pytest.raises(UserError, match=message):
        resample(times, np.zeros((times.size, 1)))


@pytest.mark.parametrize(
    "rate, jitter, drop", [(400.0, 2e-4, 0.01), (994.7, 0.0, 0.02), (100.0, 0.0, 0.0)]
)
def test_streaming_resampler_equals_the_whole_record(rate, jitter, drop):
    t = _stamps(rate, 5.0, jitter, drop, seed=5)
    x = _signal(t)
    x[t.size // 2, 0] = np.inf
    speed = 20.0 + 0.1 * t
    offline = resample(t, x, held=speed[:, None], input_rate_hz=rate)
    stream = StreamingResampler(rate, 2, 1)
    rng = np.random.default_rng(1)
    parts, i = [], 0
    while i < t.size:
        n = int(rng.integers(1, 60))
        parts.append(stream.push(t[i : i + n], x[i : i + n], speed[i : i + n, None]))
        i += n
    times = np.concatenate([p.time_s for p in parts])
    k = np.rint((times - offline.time_s[0]) * offline.rate_hz).astype(int)
    np.testing.assert_allclose(times, offline.time_s[k], rtol=0, atol=1e-12)
    assert np.all(np.diff(k) == 1) and k[0] == 0  # every grid point once, in order
    valid = np.concatenate([p.valid for p in parts])
    np.testing.assert_array_equal(valid, offline.valid[k])
    values = np.vstack([p.values for p in parts])
    np.testing.assert_allclose(values[valid], offline.values[k][valid], rtol=0, atol=1e-12)
    np.testing.assert_allclose(
        np.concatenate([p.held[:, 0] for p in parts]), offline.held[k, 0], atol=1e-12
    )
    assert (
        offline.valid[k[-1] + 1 :].sum() == 0
    )  # what was not emitted yet is not final offline either
    assert stream.gaps.bridged_samples == offline.gaps.bridged_samples


# --------------------------------------------------------------------------- IMU pose
def _drive(vehicle, rate=1000.0, **kw):
    road = make_profile(class_gd_n0("C"), 500.0, seed=11, x0_m=-10.0)
    return simulate_drive(
        vehicle, road, 20.0, duration_s=15.0, rate_hz=rate, start_m=0.0, seed=11, **kw
    )


def _rms_rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.mean((a - b) ** 2)) / np.sqrt(np.mean(b**2)))


def test_a_moved_and_turned_imu_gives_the_centroid_accelerations(micro_car):
    centred = from_drive(_drive(micro_car), source="imu")
    moved = dataclasses.replace(
        micro_car, imu_position_m=(0.6, 0.3, 0.25), imu_orientation_rpy_rad=(0.05, -0.1, 0.4)
    )
    drive = _drive(moved)
    assert abs(drive.specific_force[:, 0].mean()) > 0.5  # the tilted sensor sees gravity on x
    m = from_drive(drive, source="imu")
    ok = m.valid & centred.valid
    # Exact where the rate derivative is (Savitzky-Golay: -4 % at 10 Hz): compare there.
    sos = signal.butter(4, 5.0, fs=m.rate_hz, output="sos")
    for j in (0, 1, 2):
        a, b = (signal.sosfiltfilt(sos, x.body_acc[:, j]) for x in (m, centred))
        assert _rms_rel(a[ok], b[ok]) < 0.01, j
    # The contract: sensor channels turned into the body frame, at the IMU point.
    assert m.imu is not None and np.allclose(m.imu.position_m, (0.6, 0.3, 0.25))
    np.testing.assert_allclose(
        m.imu.gyro_radps[ok][:, :2], centred.imu.gyro_radps[ok][:, :2], atol=1e-6
    )
    # Ignoring the pose (what every identifier did before) is far off.
    naive = from_imu(
        drive.time_s,
        drive.speed_mps,
        np.column_stack(
            [np.full(len(drive), np.nan), np.full(len(drive), np.nan), drive.specific_force[:, 2]]
        ),
        drive.gyro,
        input_rate_hz=1000.0,
    )
    assert _rms_rel(naive.body_acc[ok, 0], centred.body_acc[ok, 0]) > 0.2


def test_a_tilted_imu_needs_its_x_and_y_axes():
    t = np.arange(2000) / 400.0
    nan = np.full(t.size, np.nan)
    force = np.column_stack([nan, nan, np.full(t.size, 9.8)])
    gyro = np.column_stack([np.zeros(t.size), np.zeros(t.size), nan])
    from_imu(t, 20.0, force, gyro)  # level: z alone is enough
    with pytest.raises(UserError, match="imu_accel_x_mps2"):
        from_imu(t, 20.0, force, gyro, pose=ImuPose(orientation_rpy_rad=(0.0, 0.2, 0.0)))
    with pytest.raises(UserError, match="roll rate"):
        from_imu(
            t,
            20.0,
            force,
            np.column_stack([nan, np.zeros(t.size), nan]),
            pose=ImuPose((0.0, 0.4, 0.0)),
        )


@pytest.mark.parametrize(
    "imu, message",
    [
        ({"position_m": [10.0, 0.0, 0.0]}, "10.00 m from the body centroid"),
        (
            {"orientation_rpy_rad": [0.0, float("nan"), 0.0]},
            "orientation_rpy_rad' must be three finite",
        ),
        ({"orientation_rpy_rad": [0.0, 0.1]}, "orientation_rpy_rad' must be three finite"),
    ],
)
def test_implausible_imu_pose_is_a_config_error(micro_car_tree, imu, message):
    tree = dict(micro_car_tree, imu=imu)
    with pytest.raises(ConfigError, match=message):
        vehicle_from_dict(tree)


@pytest.fixture
def micro_car_tree():
    import yaml

    from road_id.resources import default_vehicle_file

    return yaml.safe_load(default_vehicle_file().read_text())


def test_the_imu_pose_is_part_of_the_digest_of_imu_models(micro_car):
    moved = dataclasses.replace(micro_car, imu_position_m=(0.6, 0.3, 0.25))
    turned = dataclasses.replace(micro_car, imu_orientation_rpy_rad=(0.0, 0.0, 0.1))
    assert len({micro_car.digest(), moved.digest(), turned.digest()}) == 3
    assert (
        micro_car.digest(include_imu=False)
        == moved.digest(include_imu=False)
        == turned.digest(include_imu=False)
    )


@pytest.mark.parametrize("rate, jitter, drop", [(400.0, 2e-4, 0.01), (1000.0, 0.0, 0.0)])
def test_streaming_imu_conversion_equals_offline(micro_car, rate, jitter, drop):
    moved = dataclasses.replace(
        micro_car, imu_position_m=(0.6, 0.3, 0.25), imu_orientation_rpy_rad=(0.0, 0.05, 0.1)
    )
    drive = _drive(moved, rate, jitter_s=jitter, drop_fraction=drop, noise=0.03)
    offline = from_drive(drive, source="imu", use_roll=True)
    conv = ImuStreamConverter(rate, pose=moved.imu_pose, use_roll=True)
    chunks = [
        conv.push(
            drive.time_s[i : i + 50],
            drive.speed_mps[i : i + 50],
            drive.specific_force[i : i + 50],
            drive.gyro[i : i + 50],
        )
        for i in range(0, len(drive), 50)
    ]
    t = np.concatenate([c.time_s for c in chunks])
    k = np.rint((t - offline.time_s[0]) * conv.rate_hz).astype(int)
    # from the record's first grid point on; the first half window is invalid, as offline
    valid = np.concatenate([c.valid for c in chunks])
    assert k[0] == 0 and np.all(np.diff(k) == 1) and not valid[: conv.half].any()
    np.testing.assert_array_equal(valid, offline.valid[k])
    acc = np.vstack([c.body_acc for c in chunks])
    np.testing.assert_allclose(acc[valid], offline.body_acc[k][valid], rtol=0, atol=1e-9)
    force = np.vstack([c.imu.specific_force_mps2 for c in chunks if len(c)])
    np.testing.assert_allclose(
        force[valid], offline.imu.specific_force_mps2[k][valid], rtol=0, atol=1e-9
    )
    assert conv.gaps.bridged_samples == offline.gaps.bridged_samples


def test_the_nodes_converter_interface_still_works_at_odd_rates():
    rate = 397.0
    t = _stamps(rate, 3.0, 2e-4, 0.01)
    conv = StreamingImuConverter(rate)
    out_t, out_u, body = conv.push(
        t,
        np.full(t.size, 20.0),
        np.full(t.size, 9.80665),
        np.zeros(t.size),
        0.01 * np.sin(2 * np.pi * 2.0 * t),
    )
    assert conv.rate_hz == 400.0 and out_t.size > 0.9 * 3.0 * 400.0
    good = np.all(np.isfinite(body[:, [0, 2]]), axis=1)
    assert good.mean() > 0.95
    np.testing.assert_allclose(
        body[good, 2], 0.01 * 2 * np.pi * 2.0 * np.cos(2 * np.pi * 2.0 * out_t[good]), atol=1e-3
    )  # 0.126 rad/s^2 amplitude
    np.testing.assert_allclose(body[good, 0], 0.0, atol=1e-9)


def test_streaming_body_conversion_equals_offline():
    rate = 832.0
    t = _stamps(rate, 4.0, 1e-4, 0.02, seed=9)
    acc = np.column_stack([_signal(t)[:, 0], 0.5 * _signal(t)[:, 0], -_signal(t)[:, 0]])
    offline = from_body(t, 20.0, acc[:, 0], acc[:, 2], acc[:, 1], input_rate_hz=rate)
    conv = BodyStreamConverter(rate, use_roll=True)
    chunks = [conv.push(t[i : i + 33], 20.0, acc[i : i + 33]) for i in range(0, t.size, 33)]
    k = np.rint((np.concatenate([c.time_s for c in chunks]) - t[0]) * conv.rate_hz).astype(int)
    valid = np.concatenate([c.valid for c in chunks])
    np.testing.assert_array_equal(valid, offline.valid[k])
    out = np.vstack([c.body_acc for c in chunks])
    np.testing.assert_allclose(out[valid], offline.body_acc[k][valid], rtol=0, atol=1e-12)
    assert offline.rate_hz == pytest.approx(800.0)


def test_long_records_are_resampled_in_blocks_with_the_same_numbers(monkeypatch):
    import road_id.resampling as resampling

    t = _stamps(1000.0, 12.0, 1e-4, 0.01, seed=2)
    whole = resample(t, _signal(t))
    monkeypatch.setattr(resampling, "_BLOCK", 997)
    blocks = resample(t, _signal(t))
    np.testing.assert_array_equal(blocks.valid, whole.valid)
    np.testing.assert_array_equal(blocks.values, whole.values)


def test_streaming_resampler_works_on_epoch_stamps():
    """ROS stamps are ~1.8e9 s (0.2 us resolution): 1 kHz chunks stay valid and equal offline."""
    from road_id.resampling import StreamingResampler, resample

    t = 1_797_346_820.0 + np.arange(3000) * 1e-3  # what a 1 kHz driver stamps, as float s
    x = np.sin(2 * np.pi * 3.0 * (t - t[0]))[:, None]
    offline = resample(t, x, input_rate_hz=1000.0)
    stream = StreamingResampler(1000.0, 1)
    parts = [stream.push(t[i : i + 20], x[i : i + 20]) for i in range(0, t.size, 20)]
    grid = np.concatenate([p.time_s for p in parts])
    valid = np.concatenate([p.valid for p in parts])
    values = np.concatenate([p.values for p in parts])
    k = np.rint((grid - offline.time_s[0]) * 1000.0).astype(int)
    assert grid.size > 2900 and np.all(np.diff(k) == 1) and k[0] == 0
    assert valid[20:].all()  # all but the filter's start-up, where offline is invalid too
    np.testing.assert_array_equal(valid, offline.valid[k])
    np.testing.assert_allclose(values[valid], offline.values[k][valid], rtol=0, atol=1e-9)


@pytest.mark.parametrize("value", [1e30, 1000.0])
def test_readings_beyond_full_scale_are_masked_and_counted_offline(value):
    """One accelerometer reading far beyond any IMU's range is a fault: masked, counted, no NaN."""
    t = np.arange(4000) / 1000.0
    force = np.zeros((t.size, 3))
    force[:, 2] = 9.80665 + 0.5 * np.sin(2 * np.pi * 1.3 * t)
    gyro = np.zeros((t.size, 3))
    gyro[:, 1] = 0.05 * np.sin(2 * np.pi * 1.5 * t)
    clean = from_imu(t, 20.0, force, gyro)
    force[2000, 2] = value
    m = from_imu(t, 20.0, force, gyro)
    assert m.gaps.invalid_samples == 1
    assert not m.valid[np.abs(m.time_s - 2.0) < 0.005].any()
    assert np.all(np.isfinite(m.body_acc[m.valid][:, [0, 2]]))
    far = m.valid & (np.abs(m.time_s - 2.0) > 0.1)
    np.testing.assert_allclose(m.body_acc[far], clean.body_acc[far], atol=1e-9)
    body = from_body(t, 20.0, force[:, 2] - 9.80665, gyro[:, 1])
    assert (
        body.gaps.invalid_samples == 1 and not body.valid[np.abs(body.time_s - 2.0) < 0.002].any()
    )


# --------------------------------------------------------------------------- the input's own rate
def test_stamp_period_sees_through_jitter_drops_and_an_off_nominal_clock():
    """A 401.3 Hz IMU running 0.7 % fast, 0.2 ms jitter, 1 % dropped and one 0.1 s gap."""
    from road_id.model.imu import StreamTiming
    from road_id.series import stamp_period_s

    true_rate = 401.3 * 1.007
    t = StreamTiming(true_rate, 2e-4, 0.01).stamps(20.0, np.random.default_rng(3))
    t = np.concatenate([t[t < 8.0], t[t > 8.1]])
    assert 1.0 / stamp_period_s(t) == pytest.approx(true_rate, rel=1e-5)
    assert 1.0 / stamp_period_s(t[t < 2.0]) == pytest.approx(true_rate, rel=1e-4)
    # The median interval, what the resampler took before, is off by 50 times more.
    assert abs(1.0 / np.median(np.diff(t)) / true_rate - 1.0) > 1e-3
    assert np.isnan(stamp_period_s(np.array([1.0])))


def test_rate_probe_measures_the_first_two_seconds_and_mismatches_are_named():
    from road_id.streaming import RateProbe, rate_mismatch

    t = 5.0 + np.arange(3000) / 980.0
    probe = RateProbe()
    assert all(probe.push(t[i : i + 20]) is None for i in range(0, 1960, 20))
    assert probe.push(t[1960:1980]) == pytest.approx(980.0, rel=1e-9)
    assert probe.push(t[1980:2000]) == probe.rate_hz  # kept until reset
    probe.reset()
    assert probe.rate_hz is None and probe.push(t[:10]) is None
    assert rate_mismatch(980.0, 1000.0) is None  # 2 % off: the same grid, taken
    reason = rate_mismatch(400.0, 1000.0)
    assert "400.0 Hz (measured from its stamps)" in reason and "-60.0 %" in reason
    assert rate_mismatch(1060.0, 1000.0) is not None  # 6 % off: refused
    assert rate_mismatch(100.0, 103.0) is None and rate_mismatch(100.0, 120.0) is not None
