"""Acceptance of the offline calibration on held-out drives of cars it is not told about.

Each drive: 2.5-3 km of class C road at 60-90 km/h, 3 % noise, body layout at 500 Hz (enough for
the 0.5-20 Hz band). The calibration gets the book car (the micro car) and the measurements only.
"""

from __future__ import annotations

import numpy as np
import pytest

from road_id.calibration import calibrate
from road_id.calibration.compare import response_error
from road_id.calibration.parameters import field_value
from road_id.calibration.vehicle_yaml import calibration_section
from road_id.model.vehicle import load_vehicle
from test.calibration.cases import CASES, case_measurements, true_car

BOOK = load_vehicle()


def _check_fields_cover_truth(cal, truth) -> None:
    for path, entry in calibration_section(cal)["fields"].items():
        low, high = entry["interval_95"]
        true_value = field_value(truth, path)
        assert low <= true_value <= high, f"{path}: {true_value:g} outside [{low:g}, {high:g}]"


@pytest.mark.parametrize(
    "name, use_roll", [("payload", False), ("dampers", False), ("mix", False), ("mix", True)]
)
def test_the_fitted_car_responds_like_the_true_one(name, use_roll):
    truth = true_car(CASES[name])
    cal = calibrate(BOOK, case_measurements(name, use_roll=use_roll))
    book_error = response_error(BOOK, truth)
    assert book_error > 0.2, "the case must be one the book car gets wrong"
    fitted_error = response_error(cal.fitted, truth)
    assert fitted_error <= 0.05, f"fitted car off by {fitted_error:.3f} (book {book_error:.3f})"
    _check_fields_cover_truth(cal, truth)
    mass = cal.estimate("mass")
    assert (mass.high - mass.low) / 2 <= 0.10 * mass.scale
    lo, hi = cal.gd_interval_95
    assert lo <= CASES[name].gd_n0_m3 <= hi
    assert not cal.unidentified  # 2.5-3 km identifies every parameter


def test_on_the_book_car_calibration_changes_nothing_beyond_its_uncertainty():
    cal = calibrate(BOOK, case_measurements("book"))
    for e in cal.estimates:
        assert e.low <= 1.0 <= e.high, f"{e.parameter.name}: x{e.scale:.3f} [{e.low}, {e.high}]"
    assert response_error(cal.fitted, BOOK) <= 0.05
    # so the identifiers keep the book car: calibration costs no accuracy there
    assert cal.book_consistent and cal.car_to_use is BOOK


def test_a_car_unlike_its_book_is_identified_on_the_fit():
    cal = calibrate(BOOK, case_measurements("payload"))
    assert not cal.book_consistent and cal.car_to_use is cal.fitted


def test_the_intervals_are_honest_across_drives():
    """Over held-out drives of one car the 95 % intervals hold the truth about 95 % of the time."""
    from road_id.model.road import make_profile
    from road_id.model.simulation import simulate_drive
    from road_id.signals import from_drive

    truth = true_car(CASES["payload"])
    hits, total, z = 0, 0, []
    for k in range(6):
        u = (60.0 + 6 * k) / 3.6
        road = make_profile(256e-6, 2520.0, seed=920_000 + k, x0_m=-10.0)
        drive = simulate_drive(
            truth,
            road,
            u,
            duration_s=2500.0 / u,
            rate_hz=250.0,
            noise=0.03,
            seed=920_000 + k,
            start_m=0.0,
        )
        cal = calibrate(BOOK, from_drive(drive, use_roll=False))
        for e in cal.estimates:
            true_scale = CASES["payload"].scales.get(e.parameter.name, 1.0)
            hits += e.low <= true_scale <= e.high
            total += 1
            z.append(np.log(e.scale / true_scale) / (np.log(e.high / e.low) / (2 * 1.96)))
    assert hits / total >= 0.8, f"only {hits} of {total} intervals hold the truth"
    assert np.sqrt(np.mean(np.square(z))) < 1.5  # the scatter is what the intervals say


def test_springs_can_be_fitted_too_and_their_intervals_hold_the_truth():
    truth = true_car(CASES["payload"])
    cal = calibrate(BOOK, case_measurements("payload"), ("mass", "damping", "springs", "tyre"))
    assert {e.parameter.name for e in cal.estimates} >= {"springs_front", "springs_rear"}
    _check_fields_cover_truth(cal, truth)


def test_a_drive_whose_speed_keeps_changing_is_used_whole():
    """75 +- 15 km/h over a minute: each 8 s segment is modelled at the speeds of its quarters."""
    from road_id.model.road import make_profile
    from road_id.model.simulation import simulate_drive
    from road_id.signals import from_drive

    truth = true_car(CASES["payload"])
    road = make_profile(256e-6, 3300.0, seed=940_001, x0_m=-10.0)
    drive = simulate_drive(
        truth,
        road,
        lambda t: (75.0 + 15.0 * np.sin(2 * np.pi * t / 60)) / 3.6,
        duration_s=140.0,
        rate_hz=500.0,
        noise=0.03,
        seed=940_001,
        start_m=0.0,
    )
    cal = calibrate(BOOK, from_drive(drive, use_roll=False))
    assert cal.distance_m > 0.9 * drive.distance_m[-1]
    assert response_error(cal.fitted, truth) <= 0.05
    _check_fields_cover_truth(cal, truth)
