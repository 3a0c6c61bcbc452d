"""Per-segment roughness rows: tracks, HRI, tails, and bad input."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from road_id.errors import UserError
from road_id.roughness import RoughnessWarning, iri, iri_steps, segment_roughness

from .roads import iso_road


# --------------------------------------------------------------------------- segments and tracks
def test_segments_tracks_and_hri() -> None:
    x, left = iso_road(256e-6, 1000.0, 0.25, seed=1)
    _, other = iso_road(256e-6, 1000.0, 0.25, seed=2)
    right = 0.8 * left + 0.6 * other
    rows = segment_roughness(x, {"left": left, "right": right}, segment_m=100.0)
    # 0 .. 999.75 m: nine full segments and a 99.75 m tail (more than half a segment).
    assert [r.track for r in rows[:3]] == ["left", "right", "hri"]
    assert len(rows) == 30
    assert rows[-1].start_m == 900.0 and rows[-1].end_m == pytest.approx(999.75)
    avg = 0.5 * (left + right)
    steps = iri_steps(x, avg)
    first = (steps.centre_m >= 0) & (steps.centre_m < 100)
    assert rows[2].iri_m_per_km == pytest.approx(steps.rectified_m_per_km[first].mean(), rel=1e-12)
    for r in rows:
        assert np.isfinite([r.iri_m_per_km, r.gd_n0_m3]).all() and r.valid_fraction == 1.0
    # An estimator's own average replaces (left + right) / 2 for the HRI.
    with_avg = segment_roughness(x, {"left": left, "right": right, "avg": left}, segment_m=100.0)
    assert with_avg[2].iri_m_per_km == pytest.approx(with_avg[0].iri_m_per_km)


def test_short_tail_is_not_reported_and_said_so() -> None:
    x = np.arange(0.0, 230.0 + 1e-9, 0.25)
    y = 0.003 * np.sin(x)
    with pytest.warns(RoughnessWarning, match=r"last 30\.00 m"):
        rows = segment_roughness(x, {"single": y}, segment_m=100.0)
    assert [(r.start_m, r.end_m) for r in rows] == [(0.0, 100.0), (100.0, 200.0)]


# --------------------------------------------------------------------------- bad input
def test_profile_shorter_than_startup_is_a_clear_error() -> None:
    x = np.arange(0.0, 10.0, 0.25)
    with pytest.raises(UserError, match="11 m"):
        iri(x, np.zeros_like(x))
    with pytest.raises(UserError, match="11 m"):
        segment_roughness(x, {"single": np.zeros_like(x)})


def test_non_monotonic_distance_is_an_error() -> None:
    x = np.arange(0.0, 50.0, 0.25)
    x[40] = x[38]
    with pytest.raises(UserError, match="sample 40: distance_m 9.5 does not increase"):
        iri(x, np.zeros_like(x))


def test_irregular_spacing_is_resampled_with_a_warning() -> None:
    rng = np.random.default_rng(5)
    x_reg, y_reg = iso_road(256e-6, 1000.0, 0.1, seed=6, n_max=2.0)
    x = np.sort(x_reg[0] + (x_reg - x_reg[0]) * 1.0 + rng.uniform(-0.03, 0.03, x_reg.size))
    x[0], x[-1] = x_reg[0], x_reg[-1]
    y = np.interp(x, x_reg, y_reg)
    with pytest.warns(RoughnessWarning, match=r"resampled .* uniform spacing of 0\.1"):
        value = iri(x, y)
    assert value == pytest.approx(iri(x_reg, y_reg), rel=0.03)


def test_nan_stretch_is_excluded_from_its_segment_and_named() -> None:
    x, y = iso_road(256e-6, 500.0, 0.25, seed=8)
    clean = segment_roughness(x, {"single": y})
    holed = y.copy()
    holed[(x >= 230.0) & (x <= 240.0)] = np.nan
    holed[(x >= 400.0) & (x < 470.0)] = np.nan  # 70 % of the fifth segment
    with pytest.warns(RoughnessWarning) as record:
        rows = segment_roughness(x, {"single": holed})
    text = " ".join(str(w.message) for w in record)
    assert "230.00-240.00 m" in text and "400.00-469.75 m" in text
    assert "400.00-499.75 m" in text  # the dropped (tail) segment is named
    assert [r.start_m for r in rows] == [0.0, 100.0, 200.0, 300.0]
    assert rows[0] == clean[0] and rows[1] == clean[1]  # before the gap: untouched
    assert 0.85 < rows[2].valid_fraction < 0.95
    assert rows[2].iri_m_per_km == pytest.approx(clean[2].iri_m_per_km, rel=0.25)
    for r in rows:
        assert np.isfinite([r.iri_m_per_km, r.gd_n0_m3, r.valid_fraction]).all()


def test_all_missing_profile_is_an_error_not_nan() -> None:
    x = np.arange(0.0, 50.0, 0.25)
    y = np.full_like(x, np.nan)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RoughnessWarning)
        with pytest.raises(UserError, match="start-up"):
            iri(x, y)


def test_bad_tracks_and_parameters() -> None:
    x = np.arange(0.0, 50.0, 0.25)
    z = np.zeros_like(x)
    with pytest.raises(UserError, match="both 'left' and 'right'"):
        segment_roughness(x, {"left": z})
    with pytest.raises(UserError, match="unknown track"):
        segment_roughness(x, {"middle": z})
    with pytest.raises(UserError, match="segment length"):
        segment_roughness(x, {"single": z}, segment_m=0.0)
    with pytest.raises(UserError, match="band_wavelength_m"):
        segment_roughness(x, {"single": z}, band_wavelength_m=(30.0, 0.5))
    with pytest.raises(UserError, match="has 3 elevations"):
        iri(x, z[:3])
