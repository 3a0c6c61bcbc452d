"""Identification on the calibrated car: a known car's accuracy from the book car and a drive.

The drive is calibrated (book car + measurements only) and then identified on the fitted car;
scored against its true road in the 0.5-30 m band (axle average) and by the HRI of 100 m segments.
Drives at 1 kHz, the identifiers' input rate.
"""

from __future__ import annotations

import pytest

from road_id.calibration import calibrate
from road_id.evaluation.evaluate import _segment_agreement
from road_id.evaluation.scoring import score_estimate
from road_id.identification import dataset, registry
from road_id.identification.identify import (
    build_identifier,
    identifier_for_model,
    identify_measurements,
)
from road_id.identification.training import TrainingSpec, train
from road_id.model.vehicle import load_vehicle
from road_id.signals import from_drive
from test.calibration.cases import CASES, case_drive, true_car

BOOK = load_vehicle()


def _identify(car, drive, method: str, model=None) -> tuple[float, float]:
    m = from_drive(drive, use_roll=False)
    identifier = (
        build_identifier(car, method=method) if model is None else identifier_for_model(model, car)
    )
    est = identify_measurements(identifier, m)
    distance = dataset.front_axle_distance(m.time_s, m.speed_mps)
    scores = score_estimate(est, distance, drive.q[:, :2], identifier.band_m)
    error = scores["avg"].relative_rms_error
    hri, _, _ = _segment_agreement(est, distance, drive.q[:, :2], False)
    return error, hri


@pytest.mark.parametrize("name", ["payload", "dampers", "mix"])
def test_kalman_on_the_fitted_car(name):
    drive = case_drive(name, 1000.0)
    fitted = calibrate(BOOK, from_drive(drive, use_roll=False)).fitted
    error, hri = _identify(fitted, drive, "kalman")
    assert error <= 0.05, f"kalman on the fitted car: {error:.3f}"
    assert hri >= 0.9, f"HRI within 10 % in only {100 * hri:.0f} % of the segments"
    book_error, _ = _identify(BOOK, drive, "kalman")
    assert book_error > 2 * error  # the calibration is what makes the difference


@pytest.mark.slow
def test_the_default_method_on_the_fitted_car_does_as_well_as_on_the_true_car():
    """Trains the default method for the fitted and for the true car.

    On a smaller spec than the default model's (speeds 55-95 km/h around the drive's 75, class
    C, no lift-off drives) to keep the suite short; the learned stage is the same.
    """
    drive = case_drive("mix", 1000.0)
    fitted = calibrate(BOOK, from_drive(drive, use_roll=False)).fitted
    spec = TrainingSpec.for_method(
        registry.DEFAULT,
        speeds_kmh=(55.0, 75.0, 95.0),
        classes=("C",),
        length_m=500.0,
        lift_off=(),
    )
    true = true_car(CASES["mix"])
    error, hri = _identify(fitted, drive, registry.DEFAULT, train(fitted, spec))
    true_error, _ = _identify(true, drive, registry.DEFAULT, train(true, spec))
    assert error <= 0.06, f"{registry.DEFAULT} on the fitted car: {error:.3f}"
    assert error <= true_error + 0.01, f"fitted car {error:.3f}, true car {true_error:.3f}"
    assert hri >= 0.9
