"""Drives that cannot calibrate the car say so; the command writes nothing and exits 2 (or 1)."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from road_id.calibration import CalibrationError, NotConverged, calibrate, scaled_vehicle
from road_id.calibration.vehicle_yaml import calibration_meta
from road_id.cli import main
from road_id.io.drive_csv import write_drive_csv
from road_id.model.road import make_profile
from road_id.model.simulation import simulate_drive
from road_id.model.vehicle import load_vehicle
from road_id.resources import default_vehicle_file
from road_id.signals import from_body, from_drive

BOOK = load_vehicle()


def _drive(car, length_m: float, speed_mps: float = 20.0, seed: int = 930_001):
    road = make_profile(256e-6, length_m + 20.0, seed=seed, x0_m=-10.0)
    return simulate_drive(
        car,
        road,
        speed_mps,
        duration_s=length_m / speed_mps,
        rate_hz=250.0,
        noise=0.03,
        seed=seed,
        start_m=0.0,
    )


def test_a_drive_under_300_m_is_refused_and_nothing_written(tmp_path, capsys):
    csv = tmp_path / "short.csv"
    write_drive_csv(csv, _drive(BOOK, 250.0))
    out = tmp_path / "fitted.yaml"
    assert main(["calibrate", str(csv), "--out", str(out)]) == 2
    assert "too little usable driving" in capsys.readouterr().err
    assert not out.exists()


def test_a_car_at_rest_is_refused():
    t = np.arange(0.0, 120.0, 1 / 250)
    rng = np.random.default_rng(1)
    m = from_body(
        t, np.zeros(t.size), 0.01 * rng.standard_normal(t.size), 0.01 * rng.standard_normal(t.size)
    )
    with pytest.raises(CalibrationError, match="too little usable driving"):
        calibrate(BOOK, m)


def test_a_road_too_smooth_for_the_sensor_noise_is_refused():
    t = np.arange(0.0, 150.0, 1 / 250)
    rng = np.random.default_rng(2)
    m = from_body(
        t,
        np.full(t.size, 20.0),
        0.01 * rng.standard_normal(t.size),
        0.01 * rng.standard_normal(t.size),
    )
    with pytest.raises(CalibrationError, match="too smooth"):
        calibrate(BOOK, m)


def test_a_fit_that_does_not_converge_says_so_and_keeps_the_book_values(tmp_path, capsys):
    car = scaled_vehicle(BOOK, {"mass": 4.0})  # no calibration: another vehicle
    with pytest.raises(NotConverged):
        calibrate(BOOK, from_drive(_drive(car, 1500.0), use_roll=False))
    csv = tmp_path / "other_car.csv"
    write_drive_csv(csv, _drive(car, 1500.0))
    out = tmp_path / "fitted.yaml"
    assert main(["calibrate", str(csv), "--out", str(out)]) == 1
    assert "did not converge" in capsys.readouterr().err
    assert not out.exists()


def test_a_short_drive_reports_what_it_cannot_separate():
    """On 350 m, scaling mass, dampers and springs together is seen only through the wheel hop."""
    cal = calibrate(
        BOOK,
        from_drive(_drive(BOOK, 350.0), use_roll=False),
        ("mass", "damping", "springs", "tyre"),
    )
    assert cal.unidentified
    weights = cal.unidentified[0].weights
    together = [
        weights[n]
        for n in ("mass", "damping_front", "damping_rear", "springs_front", "springs_rear")
    ]
    assert min(together) > 0.3  # the common scale of body mass, dampers and springs
    for e in cal.estimates:  # no guess: the book value stands within the wide interval
        assert e.low <= 1.0 <= e.high


def test_the_fitted_file_is_a_complete_vehicle_file(tmp_path, capsys):
    car = scaled_vehicle(BOOK, {"mass": 1.2})
    csv = tmp_path / "drive.csv"
    write_drive_csv(csv, _drive(car, 1200.0, seed=930_002))
    out = tmp_path / "fitted.yaml"
    assert main(["calibrate", str(csv), "--params", "mass,damping", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "sprung mass" in printed and "[" in printed and "%" in printed
    fitted = load_vehicle(out)
    assert fitted.mass_kg != BOOK.mass_kg
    assert fitted.corners[0].tyre_stiffness_n_per_m == BOOK.corners[0].tyre_stiffness_n_per_m
    assert (fitted.a_m, fitted.b_m, fitted.track_m) == (BOOK.a_m, BOOK.b_m, BOOK.track_m)
    tree = yaml.safe_load(out.read_text())
    fields = tree["calibration"]["fields"]
    assert set(fields) == {
        "body.mass_kg",
        "body.roll_inertia_kgm2",
        "body.pitch_inertia_kgm2",
        *(
            f"corners.{c}.damper_ns_per_m"
            for c in ("front_left", "front_right", "rear_left", "rear_right")
        ),
    }
    low, high = fields["body.mass_kg"]["interval_95"]
    assert low < fields["body.mass_kg"]["value"] == fitted.mass_kg < high
    assert "not_separable" in tree["calibration"]
    assert out.read_text().startswith("# micro_car calibrated by 'road-id calibrate'")
    meta = calibration_meta(out)  # what 'road-id report --vehicle' lists
    assert meta["fitted mass"].startswith(f"x{tree['calibration']['scales']['mass']['value']:.3f}")
    assert calibration_meta(default_vehicle_file()) == {}


def test_identify_calibrate_identifies_on_the_fitted_car(tmp_path, capsys):
    car = scaled_vehicle(BOOK, {"mass": 1.2})
    csv = tmp_path / "drive.csv"
    write_drive_csv(csv, _drive(car, 1200.0, seed=930_003))
    est = tmp_path / "est.csv"
    assert (
        main(["identify", str(csv), "--method", "kalman", "--calibrate", "--out", str(est)]) == 0
    )
    printed = capsys.readouterr().out
    assert "calibrated micro_car" in printed and "sprung mass" in printed and est.exists()
    assert main(["identify", str(csv), "--calibrate", "--model", "m.npz", "--out", str(est)]) == 2
