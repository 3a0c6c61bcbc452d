"""How a drive's estimate is put onto the rating grid (road_id.fleet.drive_segments.onto_grid)."""

from __future__ import annotations

import numpy as np

from road_id.fleet.drive_segments import GRID_DX_M, onto_grid
from road_id.identification.targets import bandpass_distance
from road_id.model.iso8608 import class_gd_n0
from road_id.model.road import make_profile
from road_id.roughness import segment_roughness


def _hri(grid: np.ndarray, values: np.ndarray) -> np.ndarray:
    rows = segment_roughness(grid, {"single": values}, 100.0)
    return np.array([r.iri_m_per_km for r in rows if r.end_m - r.start_m >= 99.9])


def test_a_profile_on_the_estimate_grid_keeps_its_hri():
    # A true class C road in the identifiers' 0.5-30 m band sampled every 0.1 m (the estimate's
    # grid), put onto the 0.05 m rating grid: its HRI per 100 m against the same band's on the
    # fine grid. Linear interpolation reads low (the short waves it attenuates: -0.46 % on the
    # fleet's route), the spline does not (0.002 %).
    road = make_profile(class_gd_n0("C"), 1010.0, seed=20201)
    avg = bandpass_distance(0.5 * (road.left_m + road.right_m), road.distance_m[1])
    grid = np.arange(0.0, 1000.0 + 1e-9, GRID_DX_M)
    truth = _hri(grid, np.interp(grid, road.distance_m, avg))
    coarse = np.arange(0.0, 1000.0 + 1e-9, 0.1)
    sampled = np.interp(coarse, road.distance_m, avg)
    spline = _hri(grid, onto_grid(grid, coarse, sampled)) / truth - 1
    linear = _hri(grid, np.interp(grid, coarse, sampled)) / truth - 1
    assert np.all(np.abs(spline) < 0.001)
    assert linear.mean() < -0.003


def test_onto_grid_leaves_holes_empty():
    x = np.r_[np.arange(0.0, 10.0, 0.1), np.arange(20.0, 30.0, 0.1)]
    y = np.sin(x)
    grid = np.arange(0.0, 30.0, 0.05)
    out = onto_grid(grid, x, y)
    hole = (grid > x[99] + 1e-9) & (grid < 20.0 - 1e-9)
    assert np.all(np.isnan(out[hole])) and np.all(np.isfinite(out[~hole & (grid <= x[-1])]))
    np.testing.assert_allclose(
        out[~hole & (grid <= x[-1])], np.sin(grid[~hole & (grid <= x[-1])]), atol=1e-4
    )
    y[5] = np.nan  # a non-finite sample is a hole between its neighbours
    out = onto_grid(grid[:150], x, y)
    assert np.all(np.isnan(out[9:12])) and np.all(np.isfinite(np.delete(out, [9, 10, 11])))
