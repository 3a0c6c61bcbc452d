"""The MuJoCo multibody virtual experiment against physics and the independent linear 7-DOF car."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest

from road_id.model.iso8608 import class_gd_n0
from road_id.model.multibody import (
    CENTROID_ABOVE_WHEELS_M,
    MultibodyCar,
    MultibodyDrive,
    build_mjcf,
    simulate_multibody_drive,
)
from road_id.model.road import TrackProfile, make_profile, wheel_inputs
from road_id.model.simulation import GRAVITY_MPS2, Drive, simulate_drive
from road_id.model.vehicle import BOUNCE, PITCH, ROLL, load_vehicle, matrices

SPEED_MPS = 80.0 / 3.6


@pytest.fixture(scope="module")
def car_params():
    return load_vehicle()


@pytest.fixture(scope="module")
def lopsided():
    """Return the micro car made asymmetric left/right and front/rear, so index errors show."""
    v = load_vehicle()
    cs = list(v.corners)
    cs[1] = dataclasses.replace(
        cs[1], spring_stiffness_n_per_m=19_000.0, tyre_stiffness_n_per_m=160_000.0
    )
    cs[2] = dataclasses.replace(cs[2], spring_stiffness_n_per_m=18_000.0, unsprung_mass_kg=30.0)
    return dataclasses.replace(v, corners=tuple(cs), imu_position_m=(0.3, -0.2, 0.1))


def _gravity_load(vehicle) -> np.ndarray:
    return -GRAVITY_MPS2 * np.array(
        [*(c.unsprung_mass_kg for c in vehicle.corners), vehicle.mass_kg, 0.0, 0.0]
    )


def _rel_rms(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.sqrt(np.mean((a - b) ** 2, axis=0)) / np.sqrt(np.mean(b**2, axis=0))


def _gravity_stiffness(car: MultibodyCar, vehicle) -> float:
    """Return ``sum_i F_i z_i`` (N m/rad, < 0): gravity's roll/pitch stiffness.

    It acts when the wheels swing under the body.

    ``F_i`` is corner i's static spring force on the body and ``z_i`` the wheel centre's height in
    the body frame at rest, for a car at its static equilibrium.
    """
    slides = car.data.qpos[7:11]
    ks = np.array([c.spring_stiffness_n_per_m for c in vehicle.corners])
    z = -CENTROID_ABOVE_WHEELS_M + slides
    return float(np.sum(ks * slides * z))


# --------------------------------------------------------------------------- the model
def test_model_is_built_from_the_vehicle_parameters(lopsided):
    car = MultibodyCar(lopsided)
    m = car.model
    assert m.nq == 7 + 4 and m.nv == 6 + 4 and m.nu == 4 and m.nmocap == 4
    total = lopsided.mass_kg + sum(c.unsprung_mass_kg for c in lopsided.corners)
    assert m.body_mass.sum() == pytest.approx(total, rel=1e-12)
    body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "body")
    assert m.body_inertia[body][:2] == pytest.approx(
        [lopsided.roll_inertia_kgm2, lopsided.pitch_inertia_kgm2]
    )
    for i, tag in enumerate(("fl", "fr", "rl", "rr")):
        joint = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"susp_{tag}")
        assert m.jnt_stiffness[joint] == lopsided.corners[i].spring_stiffness_n_per_m
        assert m.dof_damping[m.jnt_dofadr[joint]] == lopsided.corners[i].damper_ns_per_m
        assert m.actuator_biasprm[i][1] == -lopsided.corners[i].tyre_stiffness_n_per_m
        assert m.actuator_biasprm[i][2] == -lopsided.corners[i].tyre_damping_ns_per_m
    assert 'forcerange="0 ' in build_mjcf(lopsided, tyre_model="lift_off")
    assert "forcerange" not in build_mjcf(lopsided, tyre_model="point")


# --------------------------------------------------------------------------- statics
def test_static_sag_matches_the_linear_model(lopsided):
    car = MultibodyCar(lopsided)
    unloaded = car.coordinates()[:7]
    residual = car.static_equilibrium(np.zeros(4))
    assert residual < 1e-8
    sag = car.coordinates()[:7] - unloaded
    m = matrices(lopsided)
    linear = np.linalg.solve(m.K, _gravity_load(lopsided))
    # Spring and tyre deflections, and the centroid's sag, within 1 % of the linear model.
    half = lopsided.track_m / 2
    geometry = np.column_stack(
        [np.ones(4), [half, -half, half, -half], [-lopsided.a_m] * 2 + [lopsided.b_m] * 2]
    )
    springs_mb, springs_lin = geometry @ sag[4:] - sag[:4], geometry @ linear[4:] - linear[:4]
    np.testing.assert_allclose(springs_mb, springs_lin, rtol=0.01)
    np.testing.assert_allclose(sag[:4], linear[:4], rtol=0.01)  # tyres (the road is at 0)
    assert sag[BOUNCE] == pytest.approx(linear[BOUNCE], rel=0.01)
    # The body's attitude differs by gravity's moment on the wheels swinging under the tilted body
    # (a term the 7-DOF model leaves out); with it added, every coordinate agrees to 0.1 %.
    extra = np.zeros((7, 7))
    extra[ROLL, ROLL] = extra[PITCH, PITCH] = _gravity_stiffness(car, lopsided)
    corrected = np.linalg.solve(m.K + extra, _gravity_load(lopsided))
    np.testing.assert_allclose(sag, corrected, rtol=1e-3)
    assert abs(sag[ROLL] - linear[ROLL]) > 10 * abs(sag[ROLL] - corrected[ROLL])


def test_dynamic_settling_reaches_the_same_equilibrium(lopsided):
    """Released from the unloaded pose, the car comes to rest where the Newton solution says."""
    car = MultibodyCar(lopsided)
    unloaded = car.coordinates()[:7]
    m, d = car.model, car.data
    for _ in range(int(6.0 / m.opt.timestep)):
        car.set_road(np.zeros(4), np.zeros(4))
        mujoco.mj_step(m, d)
    mujoco.mj_forward(m, d)
    settled = car.coordinates()
    car.static_equilibrium(np.zeros(4))
    solved = car.coordinates()
    np.testing.assert_allclose(settled[:7] - unloaded, solved[:7] - unloaded, rtol=1e-3, atol=1e-7)
    assert np.max(np.abs(settled[7:])) < 1e-5


def test_at_rest_on_a_flat_road_the_imu_reads_plus_g(lopsided):
    flat = TrackProfile(x0_m=0.0, dx_m=0.05, left_m=np.full(401, 0.02), right_m=np.full(401, 0.02))
    drive = simulate_multibody_drive(lopsided, flat, 5.0, duration_s=1.0, rate_hz=200.0)
    np.testing.assert_allclose(
        drive.specific_force, np.tile([0.0, 0.0, GRAVITY_MPS2], (len(drive), 1)), atol=1e-6
    )
    np.testing.assert_allclose(drive.gyro, 0.0, atol=1e-9)
    np.testing.assert_allclose(drive.body_acc, 0.0, atol=1e-6)
    # Raised 20 mm by the road: every coordinate up 20 mm, the attitude unchanged.
    np.testing.assert_allclose(drive.states[:, :5], 0.02, atol=1e-6)
    np.testing.assert_allclose(drive.states[:, 5:], 0.0, atol=1e-6)
    assert np.all(drive.tyre_force_n > 2000.0)


# ------------------------------------------------------------------------ against the linear model
@pytest.fixture(scope="module")
def class_b_drives(car_params):
    road = make_profile(class_gd_n0("B"), 300.0, method="harmonic", seed=11)
    linear = simulate_drive(car_params, road, SPEED_MPS, duration_s=6.0)
    multibody = simulate_multibody_drive(car_params, road, SPEED_MPS, duration_s=6.0)
    return road, linear, multibody


def test_output_is_a_drive_on_the_same_road(class_b_drives, car_params):
    road, linear, drive = class_b_drives
    assert isinstance(drive, Drive) and isinstance(drive, MultibodyDrive)
    n = len(linear)
    for name in ("time_s", "distance_m", "speed_mps", "q"):
        np.testing.assert_allclose(getattr(drive, name), getattr(linear, name), atol=1e-12)
    assert (
        drive.states.shape == (n, 14)
        and drive.body_acc.shape == (n, 3)
        and drive.body_rate.shape == (n, 2)
    )
    assert (
        drive.specific_force.shape == (n, 3)
        and drive.gyro.shape == (n, 3)
        and drive.tyre_force_n.shape == (n, 4)
    )
    assert drive.road_offset_m == linear.road_offset_m and drive.rate_hz == 1000.0
    np.testing.assert_allclose(
        drive.q, wheel_inputs(road, drive.road_offset_m + drive.distance_m, car_params.wheelbase_m)
    )


def test_measured_rates_and_accelerations_are_consistent(class_b_drives):
    """States, rates and accelerations are each other's derivatives (nothing mislabelled)."""
    _, _, drive = class_b_drives
    dt = 1.0 / drive.rate_hz
    inner = slice(5, -5)
    for k in range(7):
        derivative = np.gradient(drive.states[:, k], dt)[inner]
        assert _rel_rms(derivative, drive.states[inner, 7 + k]) < 0.01, k
    acc = np.gradient(drive.states[:, 7 + BOUNCE], dt)[inner]
    assert _rel_rms(acc, drive.body_acc_true[inner, 0]) < 0.01
    for k, state in ((1, ROLL), (2, PITCH)):
        assert (
            _rel_rms(
                np.gradient(drive.states[:, 7 + state], dt)[inner], drive.body_acc_true[inner, k]
            )
            < 0.01
        )
    np.testing.assert_allclose(drive.body_rate, drive.gyro[:, :2])


def test_small_amplitude_agreement_with_the_linear_model(class_b_drives, car_params):
    """Class B, 80 km/h: the two independent models agree to what the physics says they should.

    The only first-order physics the 7-DOF model lacks is gravity's roll/pitch moment on the
    body's wheels swinging under it (the centroid is ~0.12 m above the wheel centres at rest): a
    relative stiffness change eps of the roll and pitch modes, which changes their response by at
    most about eps. Bounce has no such term. Everything else (second-order kinematics, unsprung
    masses swinging with the body, RK4 at 0.5 ms against exact discretisation) is below 0.5 %,
    so the bounds are eps + 1 % for roll and pitch, 1 % for bounce.
    """
    _, linear, drive = class_b_drives
    car = MultibodyCar(car_params)
    car.static_equilibrium(np.zeros(4))
    k = matrices(car_params).K
    g_stiff = abs(_gravity_stiffness(car, car_params))
    eps_roll, eps_pitch = g_stiff / k[ROLL, ROLL], g_stiff / k[PITCH, PITCH]
    settle = slice(500, None)  # both start at rest at q(0); compare after 0.5 s anyway
    rel = _rel_rms(drive.body_acc_true[settle], linear.body_acc_true[settle])
    print(
        f"class B 80 km/h body-acc relative RMS difference [z5'', roll'', pitch''] = {rel}; "
        f"eps roll {eps_roll:.4f}, pitch {eps_pitch:.4f}"
    )
    assert rel[0] < 0.01
    assert rel[1] < eps_roll + 0.01
    assert rel[2] < eps_pitch + 0.01
    # The IMU channels too (specific force z carries g; gyro against the linear rates).
    assert (
        _rel_rms(
            drive.specific_force[settle, 2] - GRAVITY_MPS2,
            linear.specific_force[settle, 2] - GRAVITY_MPS2,
        )
        < 0.01
    )
    assert _rel_rms(drive.gyro[settle, 1], linear.gyro[settle, 1]) < eps_pitch + 0.01


def test_agreement_within_one_percent_when_the_gravity_moment_vanishes(class_b_drives, car_params):
    """With the centroid at the wheel centres' height at rest, all three channels agree to 1 %."""
    road, linear, _ = class_b_drives
    probe = MultibodyCar(car_params)
    probe.static_equilibrium(np.zeros(4))
    h_unloaded = float(np.mean(probe.data.qpos[7:11]))  # the springs' mean static compression
    drive = simulate_multibody_drive(
        car_params, road, SPEED_MPS, duration_s=6.0, centroid_above_wheels_m=h_unloaded
    )
    rel = _rel_rms(drive.body_acc_true[500:], linear.body_acc_true[500:])
    print(f"h = 0 at rest: body-acc relative RMS difference = {rel}")
    assert np.all(rel < 0.01)


def test_bump_under_front_left_follows_rep_103(car_params):
    """A bump under the front-left tyre lifts the left side (roll > 0) and the nose (pitch < 0)."""
    x = np.arange(0.0, 20.0 + 1e-9, 0.01)
    bump = np.where(np.abs(x - 5.0) < 0.3, 0.015 * (1 + np.cos(np.pi * (x - 5.0) / 0.3)), 0.0)
    road = TrackProfile(x0_m=0.0, dx_m=0.01, left_m=bump, right_m=np.zeros_like(x))
    speed = 10.0
    mb = simulate_multibody_drive(car_params, road, speed, duration_s=1.0)
    lin = simulate_drive(car_params, road, speed, duration_s=1.0)
    t_front = (5.0 - 0.3 - mb.road_offset_m) / speed
    t_rear = t_front + car_params.wheelbase_m / speed
    window = (mb.time_s > t_front) & (mb.time_s < t_rear)
    for drive in (mb, lin):
        roll, pitch = drive.states[window, ROLL], drive.states[window, PITCH]
        assert roll.max() > 1e-3 and roll.max() > 5 * -roll.min()
        assert pitch.min() < -1e-3 and -pitch.min() > 5 * pitch.max()
        assert drive.gyro[window, 0].max() > 0 and drive.gyro[window, 1].min() < 0
    assert _rel_rms(mb.states[window, :7], lin.states[window, :7]).max() < 0.05


# --------------------------------------------------------------------------- nonlinearity
def test_lift_off_tyre_is_the_point_tyre_while_in_contact(car_params):
    road = make_profile(class_gd_n0("A"), 200.0, method="harmonic", seed=2)
    point = simulate_multibody_drive(
        car_params, road, SPEED_MPS, duration_s=2.0, tyre_model="point"
    )
    lift = simulate_multibody_drive(
        car_params, road, SPEED_MPS, duration_s=2.0, tyre_model="lift_off"
    )
    assert point.tyre_force_n.min() > 0  # never near lifting on a class A road
    np.testing.assert_allclose(lift.body_acc_true, point.body_acc_true, rtol=0, atol=1e-9)
    assert lift.lift_off_events.sum() == 0


def test_lift_off_on_a_very_rough_road_departs_from_the_linear_model(car_params):
    road = make_profile(class_gd_n0("F"), 300.0, method="harmonic", seed=5)
    linear = simulate_drive(car_params, road, SPEED_MPS, duration_s=5.0)
    point = simulate_multibody_drive(
        car_params, road, SPEED_MPS, duration_s=5.0, tyre_model="point"
    )
    lift = simulate_multibody_drive(
        car_params, road, SPEED_MPS, duration_s=5.0, tyre_model="lift_off"
    )
    settle = slice(500, None)
    rel_point = _rel_rms(point.body_acc_true[settle], linear.body_acc_true[settle])
    rel_lift = _rel_rms(lift.body_acc_true[settle], linear.body_acc_true[settle])
    print(
        f"class F: lift-off fraction {lift.lift_off_fraction}, events {lift.lift_off_events}; "
        f"body-acc rel. diff. vs linear: point {rel_point}, lift_off {rel_lift}"
    )
    assert np.all(lift.tyre_force_n >= 0.0)
    assert np.all(lift.lift_off_events >= 5) and np.all(lift.lift_off_fraction > 0.05)
    # The bilateral tyre would have to pull there: the linear idealisation is broken on this road.
    assert np.all(point.lift_off_fraction > 0.05) and point.tyre_force_n.min() < -1000.0
    assert np.all(rel_lift > 0.2)
    assert np.all(rel_lift > 5 * rel_point)


# --------------------------------------------------------------------------- inputs
def test_noise_follows_the_fraction_convention(car_params):
    road = make_profile(class_gd_n0("C"), 200.0, method="harmonic", seed=4)
    drive = simulate_multibody_drive(
        car_params, road, SPEED_MPS, duration_s=2.0, noise=0.05, seed=3
    )
    clean = drive.body_acc_true
    ratio = np.std(drive.body_acc - clean, axis=0) / np.sqrt(
        np.mean((clean - clean.mean(0)) ** 2, axis=0)
    )
    np.testing.assert_allclose(ratio, 0.05, rtol=0.1)
    assert np.all(np.isfinite(drive.specific_force))


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(tyre_model="rubber"), "tyre_model"),
        (dict(timestep_s=0.3e-3), "divide"),
        (dict(timestep_s=-1.0), "timestep"),
        (dict(duration_s=0.0), "duration"),
        (dict(rate_hz=0.0), "rate"),
        (dict(noise=-0.1), "noise"),
        (dict(speed_mps=np.array([20.0, 21.0])), "constant speed"),
        (dict(speed_mps=-3.0), "speed"),
        (dict(integrator="Euler"), "integrator"),
    ],
)
def test_bad_input_is_a_clear_error(car_params, kwargs, match):
    road = make_profile(class_gd_n0("A"), 100.0, method="harmonic", seed=1)
    args = dict(speed_mps=SPEED_MPS, duration_s=0.1)
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        simulate_multibody_drive(car_params, road, **args)


def test_road_too_short_is_a_clear_error(car_params):
    road = make_profile(class_gd_n0("A"), 20.0, method="harmonic", seed=1)
    with pytest.raises(ValueError, match="outside the road"):
        simulate_multibody_drive(car_params, road, SPEED_MPS, duration_s=5.0)


def test_start_where_the_car_cannot_rest_on_four_tyres_is_a_clear_error(car_params):
    """A 0.6 m diagonal twist under the car at t = 0 unloads two tyres completely."""
    left = np.r_[np.zeros(44), np.full(400, 0.6)]  # left track 0.6 m up from 2.2 m on
    road = TrackProfile(x0_m=0.0, dx_m=0.05, left_m=left, right_m=np.zeros_like(left))
    with pytest.raises(ValueError, match="static equilibrium"):
        simulate_multibody_drive(car_params, road, 5.0, duration_s=0.2, start_m=4.0)
