"""Roughness faults (issue 11): each test fails if the old silent wrong result comes back.

- a hole in the profile (a jump in distance, a NaN stretch) was bridged by a straight line:
  class A with valid_fraction 1.000 where nothing was measured;
- ``iri`` on a 2 m profile came out 65 % low without a word;
- without roll, ``iri`` wrote ``left``/``right`` rows that were copies of the axle average;
- live segments were labelled by sample count from 0, spliced across holes and resets.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

from road_id.cli import main
from road_id.errors import UserError
from road_id.identification.identify import ProfileEstimate
from road_id.io.estimate_csv import write_estimate_csv
from road_id.io.profile_csv import read_profile_csv, read_segments_csv, write_profile_csv
from road_id.model.iso8608 import class_gd_n0
from road_id.roughness import (
    RoughnessWarning,
    StreamingRoughness,
    iri,
    iri_steps,
    segment_roughness,
)
from road_id.roughness.iri import iri_steps_uniform

from .roads import iso_road


def _road(length_m: float = 1000.0, dx: float = 0.1, seed: int = 21) -> tuple:
    return iso_road(class_gd_n0("C"), length_m, dx, seed=seed)


def _quiet(fn, *args, **kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RoughnessWarning)
        return fn(*args, **kwargs)


# --------------------------------------------------------------------------- a gap is a gap
def test_a_jump_in_distance_is_a_hole_not_a_smooth_road() -> None:
    x, y = _road()
    keep = (x < 400.0) | (x >= 600.0)  # 200 m without samples
    with pytest.warns(RoughnessWarning) as record:
        rows = segment_roughness(x[keep], {"single": y[keep]})
    text = " ".join(str(w.message) for w in record)
    assert "hole" in text and "399.90-600.00 m" in text
    assert "single 400.00-500.00 m" in text and "single 500.00-600.00 m" in text
    by_start = {r.start_m: r for r in rows}
    assert 400.0 not in by_start and 500.0 not in by_start  # nothing reported where not measured
    clean = {r.start_m: r for r in segment_roughness(x, {"single": y})}
    for start in (0.0, 100.0, 200.0):  # before the hole: untouched
        assert by_start[start] == clean[start]
    for start in (300.0, 600.0):  # at its edges: almost all valid
        assert 0.99 < by_start[start].valid_fraction < 1.0
        assert by_start[start].iri_m_per_km == pytest.approx(clean[start].iri_m_per_km, rel=0.05)
    assert all(r.iso_class != "A" for r in rows)


def test_a_hole_in_an_irregular_profile_is_not_interpolated_either() -> None:
    x, y = _road(dx=0.05)
    rng = np.random.default_rng(3)
    xs = x + rng.uniform(-0.01, 0.01, x.size)  # irregular spacing: resampled
    xs[0], xs[-1] = x[0], x[-1]
    keep = (xs < 430.0) | (xs >= 650.0)
    with pytest.warns(RoughnessWarning) as record:
        steps = iri_steps(xs[keep], np.interp(xs[keep], x, y))
    text = [str(w.message) for w in record]
    assert any("resampled" in t for t in text) and any("1 hole(s)" in t for t in text)
    assert not any("elevation missing" in t for t in text)  # a hole is named as a hole
    inside = (steps.centre_m > 431.0) & (steps.centre_m < 649.0)
    assert inside.sum() > 4000 and not steps.valid[inside].any()
    assert np.all(steps.rectified_m_per_km[inside] == 0.0)


def test_the_whole_profile_iri_leaves_the_hole_out() -> None:
    x, y = _road(length_m=2000.0, seed=22)
    keep = (x < 700.0) | (x >= 1300.0)  # 600 m hole
    whole = iri(x, y)
    holed = _quiet(iri, x[keep], y[keep])
    # Both sides measured: the same road, so the same IRI (the old straight line across the
    # hole counted 600 m at almost zero and gave 29 % less).
    assert holed == pytest.approx(whole, rel=0.05)


def test_a_nan_stretch_gives_its_segment_the_true_valid_fraction() -> None:
    x, y = _road(length_m=500.0, dx=0.25, seed=23)
    holed = y.copy()
    holed[(x >= 240.0) & (x < 280.0)] = np.nan  # 40 % of the segment 200-300 m
    rows = _quiet(segment_roughness, x, {"single": holed})
    row = next(r for r in rows if r.start_m == 200.0)
    assert 0.55 < row.valid_fraction < 0.61
    assert all(r.valid_fraction == 1.0 for r in rows if r.start_m != 200.0)


def test_iri_command_on_a_profile_with_a_hole(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    x, y = _road()
    keep = (x < 400.0) | (x >= 600.0)
    path = write_profile_csv(tmp_path / "holed.csv", x[keep], {"elevation_m": y[keep]})
    out = tmp_path / "segments.csv"
    assert main(["iri", str(path), "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "road-id iri: warning: distance_m jumps over 1 hole(s)" in err
    starts = [r.start_m for r in read_segments_csv(out)]
    assert starts == [0.0, 100.0, 200.0, 300.0, 600.0, 700.0, 800.0, 900.0]


# --------------------------------------------------------------------------- spacing
def test_iri_refuses_a_profile_too_coarse_for_e1926(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    x, y = _road(length_m=2000.0, dx=0.05, seed=31)
    coarse_x, coarse_y = x[::40], y[::40]  # every 2 m
    with pytest.raises(UserError, match="2 m: too coarse for ASTM E1926"):
        iri(coarse_x, coarse_y)
    with pytest.raises(UserError, match="too coarse"):
        segment_roughness(coarse_x, {"single": coarse_y})
    with pytest.raises(UserError, match="too coarse"):
        StreamingRoughness(2.0, ("single",))
    path = write_profile_csv(tmp_path / "coarse.csv", coarse_x, {"elevation_m": coarse_y})
    assert main(["iri", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("road-id iri: error:") and "too coarse" in err[0]


def test_moderately_coarse_spacing_warns_with_the_documented_bias() -> None:
    x, y = _road(length_m=4000.0, dx=0.05, seed=50)
    reference = iri(x, y)
    with pytest.warns(RoughnessWarning, match=r"sampled every 0\.5 m, coarser than the 0\.3 m"):
        half_metre = iri(x[::10], y[::10])
    assert -0.10 < half_metre / reference - 1 < -0.03  # documented: about -6 %
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # 0.3 m: E1926's own, no warning
        fine = iri(x[::6], y[::6])
    assert abs(fine / reference - 1) < 0.03


# The figures in road_id/roughness/iri.py's docstring: mean IRI bias (%) of four 4 km class C
# roads sampled every 0.05 m and decimated to the spacing.
DOCUMENTED_SPACING_BIAS = {
    0.3: -1.3,
    0.4: -3.8,
    0.5: -6.3,
    0.6: -8.4,
    1.0: -7.8,
    1.1: -10.7,
    1.2: -18.2,
    1.5: -43.8,
    2.0: -68.7,
}


def test_the_documented_spacing_bias_is_what_iri_gives() -> None:
    roads = [_road(length_m=4000.0, dx=0.05, seed=50 + s) for s in range(4)]
    reference = [iri(x, y) for x, y in roads]
    for dx, documented in DOCUMENTED_SPACING_BIAS.items():
        step = int(round(dx / 0.05))
        if dx > 1.0:  # refused by iri: measure with the quarter car directly
            bias = [
                100 * (_steps_iri(x[::step], y[::step]) / ref - 1)
                for (x, y), ref in zip(roads, reference)
            ]
        else:
            bias = [
                100 * (_quiet(iri, x[::step], y[::step]) / ref - 1)
                for (x, y), ref in zip(roads, reference)
            ]
        assert np.mean(bias) == pytest.approx(documented, abs=0.2), dx


def _steps_iri(x: np.ndarray, y: np.ndarray) -> float:
    """Whole-profile IRI without the spacing check (what iri gave before it refused)."""
    dx = float(x[1] - x[0])
    steps = iri_steps_uniform(x, y, dx, "profile")
    return float(steps.rectified_m_per_km[steps.valid].mean())


# --------------------------------------------------------------------------- tracks
def _estimate(
    x: np.ndarray,
    avg: np.ndarray,
    separable: bool,
    left: np.ndarray | None = None,
    right: np.ndarray | None = None,
) -> ProfileEstimate:
    zeros = np.zeros_like(x)
    return ProfileEstimate(
        distance_m=x,
        time_s=x / 22.2,
        left_m=avg if left is None else left,
        right_m=avg if right is None else right,
        avg_m=avg,
        sigma_left_m=zeros,
        sigma_right_m=zeros,
        sigma_avg_m=zeros,
        method="grnn",
        tracks_separable=separable,
    )


def test_without_roll_iri_writes_the_average_as_hri_only(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    x, avg = _road(length_m=600.0)
    path = tmp_path / "no_roll.csv"
    write_estimate_csv(path, _estimate(x, avg, False))
    table = read_profile_csv(path)
    assert table.tracks_separable is False and set(table.index_tracks()) == {"avg"}
    out = tmp_path / "segments.csv"
    assert main(["iri", str(path), "--out", str(out)]) == 0
    stdout, stderr = capsys.readouterr()
    assert {r.track for r in read_segments_csv(out)} == {"hri"}
    assert "whole-profile IRI (m/km): hri " in stdout and "left" not in stdout
    assert "HRI only" in stderr
    assert main(["report", str(path), "--out", str(tmp_path / "report")]) == 0
    assert {r.track for r in read_segments_csv(tmp_path / "report" / "segments.csv")} == {"hri"}


def test_separated_tracks_keep_their_rows(tmp_path: Path) -> None:
    x, left = _road(length_m=600.0, seed=24)
    _, right = _road(length_m=600.0, seed=25)
    est = _estimate(x, 0.5 * (left + right), True, left, right)
    path = tmp_path / "roll.csv"
    write_estimate_csv(path, est)
    assert read_profile_csv(path).tracks_separable is True
    out = tmp_path / "segments.csv"
    assert main(["iri", str(path), "--out", str(out)]) == 0
    assert [r.track for r in read_segments_csv(out)][:3] == ["left", "right", "hri"]


def test_identical_tracks_without_the_flag_count_as_the_average(tmp_path: Path) -> None:
    """Profiles written before the flag: left_m == right_m everywhere is the average twice."""
    x, avg = _road(length_m=300.0)
    old = write_profile_csv(tmp_path / "old.csv", x, {"left_m": avg, "right_m": avg, "avg_m": avg})
    assert set(read_profile_csv(old).index_tracks()) == {"avg"}
    bad = write_profile_csv(
        tmp_path / "bad.csv",
        x,
        {"left_m": avg, "right_m": avg, "tracks_separable": np.arange(x.size)},
    )
    with pytest.raises(UserError, match="tracks_separable must be 1 or 0"):
        read_profile_csv(bad).index_tracks()


# --------------------------------------------------------------------------- live
def _stream_rows(
    stream: StreamingRoughness, x: np.ndarray, y: np.ndarray, block: int = 733
) -> list:
    rows = []
    for i in range(0, x.size, block):
        rows += stream.push({"single": y[i : i + block]}, x[i : i + block])
    return rows


def test_live_segments_are_placed_by_the_distance_they_are_given() -> None:
    x, y = _road(length_m=500.0, dx=0.1, seed=26)
    x = x + 33.6  # odom distance at the first sample
    stream = StreamingRoughness(0.1, ("single",))
    rows = _quiet(_stream_rows, stream, x, y)
    with pytest.warns(RoughnessWarning, match=r"not reported: single 500\.00-600\.00 m"):
        rows += stream.finish()  # 33.5 % driven: left out
    spans = [(r.start_m, r.end_m) for r in rows]
    assert spans == [(0.0, 100.0), (100.0, 200.0), (200.0, 300.0), (300.0, 400.0), (400.0, 500.0)]
    assert rows[0].valid_fraction == pytest.approx(0.664, abs=0.002)  # driven from 33.6 m
    steps = iri_steps(x, y)
    for row in rows[1:4]:
        mine = (steps.centre_m >= row.start_m) & (steps.centre_m < row.end_m)
        assert row.valid_fraction == 1.0
        assert row.iri_m_per_km == pytest.approx(steps.rectified_m_per_km[mine].mean(), rel=1e-9)


def test_live_segments_are_never_spliced_across_a_hole() -> None:
    x, y = _road(length_m=800.0, dx=0.1, seed=27)
    short = (x < 330.0) | (x >= 360.0)  # 30 m hole: missing data
    keep = short & ((x < 540.0) | (x >= 700.0))  # 160 m hole: the run restarts
    stream = StreamingRoughness(0.1, ("single",))
    rows = _quiet(lambda: _stream_rows(stream, x[keep], y[keep]) + stream.finish())
    assert stream.holes == 2 and stream.restarts == 0
    by_start = {r.start_m: r for r in rows}
    assert 0.69 < by_start[300.0].valid_fraction < 0.71  # 30 m of 100 missing
    assert 500.0 not in by_start and 600.0 not in by_start  # 40 % and 0 % driven
    assert by_start[700.0].valid_fraction == 1.0
    batch = {r.start_m: r for r in _quiet(segment_roughness, x[keep], {"single": y[keep]})}
    for start in (0.0, 100.0, 200.0, 300.0, 400.0):  # the same rows as the whole profile
        assert by_start[start].iri_m_per_km == pytest.approx(batch[start].iri_m_per_km, rel=1e-9)
        assert by_start[start].valid_fraction == pytest.approx(batch[start].valid_fraction)


def test_a_reset_closes_the_open_segment_as_partial() -> None:
    x, y = _road(length_m=600.0, dx=0.1, seed=28)
    first = x < 260.0
    stream = StreamingRoughness(0.1, ("single",))
    with pytest.warns(RoughnessWarning, match=r"goes back from 259\.90 to 0\.00 m \(a reset\)"):
        rows = _stream_rows(stream, x[first], y[first])
        rows += stream.push({"single": y[:2000]}, x[:2000])  # the distance restarts at 0
    assert stream.restarts == 1
    assert [(r.start_m, r.end_m) for r in rows] == [
        (0.0, 100.0),
        (100.0, 200.0),
        (200.0, 300.0),
        (0.0, 100.0),
    ]
    assert rows[2].valid_fraction == pytest.approx(0.6, abs=0.002)
    assert rows[3].valid_fraction == 1.0
    closed = stream.reset()  # explicit reset: 100-200 m, all driven
    assert [(r.start_m, r.end_m) for r in closed] == [(100.0, 200.0)]
    assert closed[0].valid_fraction == pytest.approx(1.0, abs=0.002)
    assert stream.push({"single": y[:10]}, x[:10] + 5000.0) == []  # a new run anywhere


def test_a_distance_off_the_grid_is_a_user_error() -> None:
    stream = StreamingRoughness(0.1, ("single",))
    stream.push({"single": np.zeros(5)}, 0.1 * np.arange(5))
    with pytest.raises(UserError, match="not on the 0.1 m grid"):
        stream.push({"single": np.zeros(2)}, np.array([0.53, 0.63]))
    with pytest.raises(UserError, match="not finite"):
        stream.push({"single": np.zeros(1)}, np.array([np.nan]))
