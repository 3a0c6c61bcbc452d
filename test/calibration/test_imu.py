"""Calibration from an IMU off the centroid: specific force at the mounting point and gyro rates.

The measurements carry the IMU's own channels (``Measurements.imu``); the fit models the lever arm
(``z5'' + y z6'' - x z7''``) and uses the rates themselves, not their smoothed derivative.
"""

from __future__ import annotations

import numpy as np
import pytest

from road_id.calibration import CalibrationError, calibrate
from road_id.calibration.compare import response_error
from road_id.model.road import make_profile
from road_id.model.simulation import ImuModel, simulate_drive
from road_id.model.vehicle import load_vehicle
from road_id.signals import ImuChannels, Measurements
from test.calibration.cases import CASES, case_drive, true_car
from test.calibration.test_offline import _check_fields_cover_truth

BOOK = load_vehicle()
POSITION = (0.6, -0.35, 0.25)  # m from the centroid: ahead, right of centre, above


def _imu_measurements(name: str, use_roll: bool, position=POSITION):
    case = CASES[name]
    u = case.speed_kmh / 3.6
    road = make_profile(case.gd_n0_m3, case.length_m + 20.0, seed=case.seed, x0_m=-10.0)
    drive = simulate_drive(
        true_car(case),
        road,
        u,
        duration_s=case.length_m / u,
        rate_hz=500.0,
        noise=0.03,
        seed=case.seed,
        start_m=0.0,
        imu=ImuModel(position_m=POSITION),
    )
    # The IMU's channels on the simulator's own uniform 500 Hz grid, with the lever arm taken as
    # ``position`` (where the vehicle file says the IMU is; a wrong one is the refused case below).
    gyro = drive.gyro.copy()
    body = drive.body_acc.copy()
    if not use_roll:
        gyro[:, 0] = np.nan
        body[:, 1] = np.nan
    return Measurements(
        drive.time_s,
        drive.speed_mps,
        body,
        use_roll,
        np.ones(len(drive), dtype=bool),
        imu=ImuChannels(drive.specific_force, gyro, np.asarray(position, dtype=float)),
        input_rate_hz=drive.rate_hz,
    )


def test_the_mix_from_an_imu_off_the_centroid():
    """The acceptance case of issue 9: +13 % mass, dampers 80 %, tyres 90 %, IMU off the centroid.

    The book car's road-only pre-fit used to zig-zag across its optimum on this drive (the
    expected information is not the Hessian where the book car misfits) until the damping was
    driven by the gain ratio (``fit._updated_damping``).
    """
    truth = true_car(CASES["mix"])
    cal = calibrate(BOOK, _imu_measurements("mix", use_roll=True))
    assert cal.channels == ("f_z", "gyro_x", "gyro_y")
    assert response_error(BOOK, truth) > 0.2
    assert response_error(cal.fitted, truth) <= 0.05
    _check_fields_cover_truth(cal, truth)
    mass = cal.estimate("mass")
    assert (mass.high - mass.low) / 2 <= 0.10 * mass.scale
    assert not cal.unidentified


def test_without_the_roll_gyro_the_intervals_widen_but_still_hold_the_truth():
    truth = true_car(CASES["mix"])
    cal = calibrate(BOOK, _imu_measurements("mix", use_roll=False))
    _check_fields_cover_truth(cal, truth)


def test_an_imu_where_the_vehicle_file_does_not_put_it_is_not_calibrated_on():
    with pytest.raises(CalibrationError, match="not from where the vehicle file puts the IMU"):
        calibrate(BOOK, _imu_measurements("mix", use_roll=False, position=(0.0, 0.0, 0.0)))


def test_an_imu_layout_csv_is_fitted_on_the_gyro_rates(tmp_path):
    """The IMU-layout CSV: the rates as measured, not the smoothed derivative (biased at 20 Hz)."""
    from road_id.cli.calibrate import calibrate_drive

    drive = case_drive("mix", 1000.0)
    csv = tmp_path / "imu.csv"
    np.savetxt(
        csv,
        np.column_stack(
            [
                drive.time_s,
                drive.speed_mps,
                drive.specific_force[:, 2],
                drive.gyro[:, 0],
                drive.gyro[:, 1],
            ]
        ),
        delimiter=",",
        header="time_s,speed_mps,accel_z_mps2,gyro_x_radps,gyro_y_radps",
        comments="",
        fmt="%.9g",
    )
    truth = true_car(CASES["mix"])
    cal = calibrate_drive(str(csv), BOOK, "mass,damping,tyre")
    assert cal.channels == ("f_z", "gyro_x", "gyro_y")
    assert response_error(cal.fitted, truth) <= 0.05
    _check_fields_cover_truth(cal, truth)


def test_calibrate_converts_a_recorded_imu_at_the_vehicle_files_pose(tmp_path):
    """``road-id calibrate`` (and ``identify --calibrate``) read the IMU where identify does.

    An IMU-layout drive recorded 0.6 / -0.35 / 0.25 m off the centroid: the fit's measurements
    carry that position and the centroid accelerations converted at it (a bag reads the same way).
    """
    import dataclasses

    from road_id.cli.calibrate import drive_measurements
    from road_id.cli.inputs import load_drive
    from road_id.io.drive_csv import write_drive_csv

    posed = dataclasses.replace(BOOK, imu_position_m=POSITION)
    road = make_profile(300e-6, 80.0, seed=972_001, x0_m=-10.0)
    drive = simulate_drive(posed, road, 20.0, duration_s=2.0, rate_hz=200.0, start_m=0.0)
    csv = tmp_path / "imu.csv"
    write_drive_csv(csv, drive, layout="imu")
    m = drive_measurements(str(csv), True, posed)
    assert m.imu is not None and np.allclose(m.imu.position_m, POSITION)
    identify_reads = load_drive(csv, posed.imu_pose).measurements
    assert np.allclose(m.body_acc, identify_reads.body_acc, equal_nan=True)
