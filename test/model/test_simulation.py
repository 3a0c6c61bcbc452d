"""The exact simulator against an ODE solver, the spectral integral, streaming, the IMU model."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from road_id.model.response import body_acceleration_rms
from road_id.model.road import make_profile
from road_id.model.simulation import GRAVITY_MPS2, ImuModel, Simulator, simulate_drive
from road_id.model.vehicle import load_vehicle, state_space, static_deflection

U = 80 / 3.6


@pytest.fixture(scope="module")
def car():
    return load_vehicle()


@pytest.mark.slow
def test_matches_lsoda_over_a_20_s_drive(car):
    road = make_profile(256e-6, 600, seed=21, x0_m=-5)
    drive = simulate_drive(car, road, U, duration_s=20.0, rate_hz=1000.0)
    ss = state_space(car)
    t, q = drive.time_s, drive.q
    slopes = np.diff(q, axis=0) / np.diff(t)[:, None]

    def rhs(time, x):
        k = min(
            int(time * 1000.0), len(t) - 2
        )  # the same piecewise-linear road the simulator assumes
        qk = q[k] + slopes[k] * (time - t[k])
        return ss.A @ x + ss.Bq @ qk + ss.Bqd @ slopes[k]

    x0 = np.concatenate([static_deflection(car, q[0]), np.zeros(7)])
    ref = solve_ivp(
        rhs, (0, t[-1]), x0, method="LSODA", t_eval=t, rtol=1e-10, atol=1e-12, max_step=1e-3
    )
    acc_ref = (ss.A[11:] @ ref.y).T
    for j in range(3):
        rel = np.sqrt(np.mean((drive.body_acc[:, j] - acc_ref[:, j]) ** 2)) / np.sqrt(
            np.mean(acc_ref[:, j] ** 2)
        )
        assert rel <= 1e-4, (j, rel)


@pytest.mark.parametrize("road_class, gd", [("C", 256e-6)])
def test_rms_matches_the_spectral_integral_within_5_percent(car, road_class, gd):
    road = make_profile(gd, 10_000, seed=5, x0_m=-5)
    drive = simulate_drive(car, road, U, duration_s=400.0, rate_hz=500.0)
    sim_rms = np.sqrt(np.mean(drive.body_acc[2500:] ** 2, axis=0))
    spectral = body_acceleration_rms(car, gd, U)
    np.testing.assert_allclose(sim_rms, spectral, rtol=0.05)
    # An independent implementation's figures (docs/method.md section 5): 1.21 m/s^2,
    # 1.96 rad/s^2 roll, 1.44 rad/s^2 pitch.
    np.testing.assert_allclose(spectral, [1.21, 1.96, 1.44], rtol=0.05)


def test_streaming_steps_and_chunks_equal_the_batch(car):
    rng = np.random.default_rng(0)
    q = np.cumsum(rng.standard_normal((3000, 4)), axis=0) * 1e-4
    batch = Simulator(car, 1e-3, q[0]).advance(q[1:])
    stepper = Simulator(car, 1e-3, q[0])
    steps = np.array([stepper.step(row) for row in q[1:]])
    chunked = Simulator(car, 1e-3, q[0])
    parts = np.vstack(
        [chunked.advance(q[1 + a : 1 + b]) for a, b in ((0, 1), (1, 500), (500, 2999))]
    )
    scale = np.abs(batch).max()
    assert np.abs(steps - batch).max() <= 1e-12 * scale
    assert np.abs(parts - batch).max() <= 1e-12 * scale


def test_imu_at_rest_reads_plus_g_and_offset_point_kinematics(car):
    flat = make_profile(1e-12, 100, seed=0, x0_m=-5)  # effectively flat
    drive = simulate_drive(car, flat, 0.0, duration_s=1.0, rate_hz=200.0)
    np.testing.assert_allclose(drive.specific_force[:, 2], GRAVITY_MPS2, atol=1e-6)
    np.testing.assert_allclose(drive.specific_force[:, :2], 0.0, atol=1e-6)
    road = make_profile(256e-6, 400, seed=2, x0_m=-5)
    pos = (0.5, 0.3, 0.2)
    offset = simulate_drive(
        car, road, U, duration_s=5.0, rate_hz=500.0, imu=ImuModel(position_m=pos)
    )
    a = offset.body_acc_true
    w = offset.states[:, [12, 13]]  # roll and pitch rates: centripetal omega x (omega x r), z part
    expected_z = a[:, 0] + pos[1] * a[:, 1] - pos[0] * a[:, 2] - pos[2] * np.sum(w**2, axis=1)
    tilt = GRAVITY_MPS2 * np.cos(offset.states[:, 5]) * np.cos(offset.states[:, 6])
    np.testing.assert_allclose(offset.specific_force[:, 2] - tilt, expected_z, rtol=0, atol=1e-9)
    np.testing.assert_allclose(offset.gyro[:, :2], offset.states[:, [12, 13]])


def test_noise_is_a_fraction_of_each_channel_rms_and_seeded(car):
    road = make_profile(256e-6, 1000, seed=4, x0_m=-5)
    clean = simulate_drive(car, road, U, duration_s=30.0, rate_hz=500.0)
    noisy = simulate_drive(car, road, U, duration_s=30.0, rate_hz=500.0, noise=0.05, seed=1)
    again = simulate_drive(car, road, U, duration_s=30.0, rate_hz=500.0, noise=0.05, seed=1)
    np.testing.assert_array_equal(noisy.body_acc, again.body_acc)
    ratio = np.std(noisy.body_acc - clean.body_acc, axis=0) / np.sqrt(
        np.mean(clean.body_acc**2, axis=0)
    )
    np.testing.assert_allclose(ratio, 0.05, rtol=0.05)
    force_noise = np.std(noisy.specific_force[:, 2] - clean.specific_force[:, 2])
    assert force_noise == pytest.approx(0.05 * np.std(clean.specific_force[:, 2]), rel=0.05)


def test_time_varying_speed_follows_the_road_in_distance(car):
    road = make_profile(256e-6, 1000, seed=9, x0_m=-5)
    drive = simulate_drive(car, road, lambda t: 10.0 + 0.5 * t, duration_s=20.0, rate_hz=500.0)
    assert drive.distance_m[-1] == pytest.approx(10 * 20 + 0.25 * 400, rel=1e-6)
    left, _ = road.at(drive.road_offset_m + drive.distance_m)
    np.testing.assert_allclose(drive.q[:, 0], left)
    assert drive.specific_force[100:-100, 0].mean() == pytest.approx(
        0.5, abs=0.05
    )  # u' shows on the x axis
