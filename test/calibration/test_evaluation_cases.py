"""``evaluate --calibration``: its cases are cars unlike their book, and its table says so."""

from __future__ import annotations

from dataclasses import replace

from road_id.calibration.evaluation import (
    calibration_cases,
    calibration_table,
    run_calibration_case,
)
from road_id.identification.training import HELDOUT_SEED_BASE
from road_id.model.vehicle import load_vehicle


def test_the_cases_are_held_out_and_the_fit_closes_the_gap():
    cases = calibration_cases(quick=True)
    assert {c.label for c in cases} >= {
        "book car",
        "payload +22 %",
        "dampers at 70 %",
        "tyres at 85 %",
    }
    assert all(c.seed > HELDOUT_SEED_BASE for c in cases)
    tyres = replace(next(c for c in cases if c.label == "tyres at 85 %"), length_m=1200.0)
    result = run_calibration_case(load_vehicle(), tyres, methods=())
    assert result.response_error_book > 0.2 and result.response_error_fitted < 0.05
    low, high = result.fitted_scales["tyre"][1:]
    assert low <= 0.85 <= high
    table = calibration_table([result])
    assert "| tyres at 85 % | IMU at the centroid | 80 |" in table
    assert "tyre 0.8" in table and "/ 0.85" in table
