"""Profile and segment CSVs, and the ``road-id iri`` command on them."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from road_id.cli import main
from road_id.errors import UserError
from road_id.io.profile_csv import (
    SEGMENT_COLUMNS,
    read_profile_csv,
    read_segments_csv,
    write_profile_csv,
    write_segments_csv,
)
from road_id.roughness import SegmentRoughness, iri, segment_roughness


def _profile(n: int = 1200, dx: float = 0.25) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    x = np.arange(n) * dx
    left = 0.004 * np.sin(2 * np.pi * x / 7.0) + 0.002 * np.sin(2 * np.pi * x / 2.3)
    right = 0.003 * np.sin(2 * np.pi * x / 5.0 + 1.0) + 0.002 * np.sin(2 * np.pi * x / 1.7)
    return x, left, right


def test_read_identify_layout_with_truth(tmp_path: Path) -> None:
    x, left, right = _profile()
    path = write_profile_csv(
        tmp_path / "p.csv",
        x,
        {
            "left_m": left,
            "right_m": right,
            "avg_m": 0.5 * (left + right),
            "time_s": x / 22.0,
            "truth_left_m": left + 1e-4,
            "truth_right_m": right,
            "truth_avg_m": 0.5 * (left + right),
        },
    )
    table = read_profile_csv(path)
    np.testing.assert_allclose(table.distance_m, x, atol=1e-6)
    est = table.estimate_tracks()
    assert set(est) == {"left", "right", "avg"}
    np.testing.assert_allclose(est["left"], left, atol=5e-7)
    truth = table.truth_tracks()
    assert truth is not None and set(truth) == {"left", "right", "avg"}
    np.testing.assert_allclose(truth["left"], left + 1e-4, atol=5e-7)
    assert "time_s" in table.columns


def test_read_single_track_with_comments_blank_fields_and_extra_text_column(
    tmp_path: Path,
) -> None:
    path = tmp_path / "p.csv"
    path.write_text(
        "# made by hand\n"
        "distance_m,elevation_m,note\n"
        "0.0,0.001,start\n"
        "\n"
        "0.25,,gap\n"
        "0.5,nan,gap\n"
        "0.75,0.002,\n"
    )
    table = read_profile_csv(path)
    assert set(table.estimate_tracks()) == {"single"}
    assert table.truth_tracks() is None
    y = table.estimate_tracks()["single"]
    assert y[0] == 0.001 and np.isnan(y[1]) and np.isnan(y[2]) and y[3] == 0.002
    assert "note" not in table.columns


@pytest.mark.parametrize(
    "body, message",
    [
        ("distance_m,elevation_m\n0,0\n0.25,0,7\n0.5,0\n", "line 3: 3 fields, the header has 2"),
        (
            "# c\ndistance_m,elevation_m\n0,0\n0.25,0\n0.5,abc\n",
            "line 5: column elevation_m is not a number",
        ),
        (
            "distance_m,elevation_m\n0,0\n0.5,0\n0.25,0\n",
            "line 4: distance_m 0.25 does not increase",
        ),
        ("distance_m,elevation_m\n0,0\n,0\n", "line 3: distance_m is missing"),
        ("x,elevation_m\n0,0\n1,0\n", "line 1: no 'distance_m' column"),
        ("", "empty file"),
        ("distance_m,elevation_m\n0,0\n", "at least 2 data rows"),
        ("distance_m,elevation_m,elevation_m\n0,0,0\n1,0,0\n", "duplicate column"),
    ],
)
def test_malformed_profile_csv_names_the_line(tmp_path: Path, body: str, message: str) -> None:
    path = tmp_path / "bad.csv"
    path.write_text(body)
    with pytest.raises(UserError, match=message):
        read_profile_csv(path)


@pytest.mark.parametrize(
    "header, message",
    [
        ("distance_m,left_m", "left_m needs right_m"),
        ("distance_m,left_m,right_m,elevation_m", "both elevation_m and"),
        ("distance_m,speed", "no profile columns"),
    ],
)
def test_ambiguous_or_missing_profile_columns(tmp_path: Path, header: str, message: str) -> None:
    path = tmp_path / "p.csv"
    n = header.count(",") + 1
    path.write_text(header + "\n" + "\n".join(",".join([str(i)] * n) for i in range(3)) + "\n")
    with pytest.raises(UserError, match=message):
        read_profile_csv(path).estimate_tracks()


def test_missing_file_is_a_user_error(tmp_path: Path) -> None:
    with pytest.raises(UserError, match="cannot read profile"):
        read_profile_csv(tmp_path / "nope.csv")


def test_segment_csv_round_trip(tmp_path: Path) -> None:
    x, left, right = _profile(n=2400)
    segments = segment_roughness(x, {"left": left, "right": right}, segment_m=100.0)
    path = write_segments_csv(tmp_path / "s.csv", segments)
    lines = path.read_text().splitlines()
    assert lines[0] == ",".join(SEGMENT_COLUMNS)
    back = read_segments_csv(path)
    assert len(back) == len(segments)
    for a, b in zip(segments, back):
        assert (a.track, a.iso_class) == (b.track, b.iso_class)
        assert b.start_m == pytest.approx(a.start_m, abs=5e-4) and b.end_m == pytest.approx(
            a.end_m, abs=5e-4
        )
        assert b.iri_m_per_km == pytest.approx(a.iri_m_per_km, abs=5e-5)
        assert b.gd_n0_m3 == pytest.approx(a.gd_n0_m3, rel=1e-4)
    again = write_segments_csv(tmp_path / "s2.csv", back)
    assert again.read_text() == path.read_text()


def test_segment_csv_bad_rows(tmp_path: Path) -> None:
    path = tmp_path / "s.csv"
    seg = SegmentRoughness(0.0, 100.0, "left", 3.0, 1e-4, "B", 1.0)
    write_segments_csv(path, [seg])
    path.write_text(path.read_text() + "100.000,200.000,middle,3.0,1e-4,B,1.000\n")
    with pytest.raises(UserError, match="line 3: unknown track 'middle'"):
        read_segments_csv(path)


def test_cli_iri_prints_table_and_whole_profile_iri(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    x, left, right = _profile(n=1000)
    path = write_profile_csv(tmp_path / "p.csv", x, {"left_m": left, "right_m": right})
    assert main(["iri", str(path), "--segment-m", "100"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("whole-profile IRI (m/km): left ")
    whole_left = float(out[0].split("left ")[1].split(",")[0])
    assert whole_left == pytest.approx(iri(x, left), abs=6e-5)
    assert out[1].split() == list(SEGMENT_COLUMNS)
    # 0 .. 249.75 m: two full segments and a 49.75 m tail (under half a segment: not reported).
    assert len(out) == 2 + 2 * 3


def test_cli_iri_writes_segments_and_warns_on_gaps(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    x, left, _ = _profile(n=1600)
    left = left.copy()
    left[500:510] = np.nan
    path = write_profile_csv(tmp_path / "p.csv", x, {"elevation_m": left})
    out_csv = tmp_path / "seg.csv"
    assert main(["iri", str(path), "--out", str(out_csv)]) == 0
    captured = capsys.readouterr()
    assert "warning: track single: elevation missing (NaN/inf) at 125.00-127.25 m" in captured.err
    rows = read_segments_csv(out_csv)
    assert [r.track for r in rows] == ["single"] * 4
    assert rows[1].valid_fraction < 1.0 and rows[0].valid_fraction == 1.0


def test_cli_iri_bad_input_exits_2_without_traceback(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    path = tmp_path / "short.csv"
    write_profile_csv(path, np.arange(20) * 0.25, {"elevation_m": np.zeros(20)})
    assert main(["iri", str(path)]) == 2
    err = capsys.readouterr().err
    assert "road-id iri: error:" in err and "11 m" in err and "Traceback" not in err
