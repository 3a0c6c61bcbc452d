"""Property tests of the CSV loaders: any content loads or is one UserError, and NaN never hides.

Arbitrary bytes, garbled CSV text and random numeric values go through
``road_id.io.drive_csv.read_numeric_csv`` (and ``road_id.io.drives.drive_from_table``),
``road_id.io.profile_csv.read_profile_csv``, ``road_id.io.road_csv.read_road_csv`` and the
``road_id.io.estimate_csv`` -> ``read_profile_csv`` round trip. The contract (issue 11): a loader
returns its table or raises :class:`road_id.errors.UserError`, never another exception; a NaN/Inf
it lets through is either kept where it was (a documented missing value, counted downstream) or
refused, never turned into a number.
"""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from road_id.errors import UserError
from road_id.fleet.positions import Positions
from road_id.identification.profile import ProfileEstimate
from road_id.io.drive_csv import read_numeric_csv
from road_id.io.drives import drive_from_table
from road_id.io.estimate_csv import write_estimate_csv
from road_id.io.profile_csv import read_profile_csv
from road_id.io.road_csv import read_road_csv

FAST = settings(max_examples=40, deadline=None)
# Pieces a garbled or hostile CSV is made of.
TOKENS = st.sampled_from(
    [",", "\n", "\r\n", '"', "#", " ", "nan", "NaN", "inf", "-inf", "1e400", "-", "e", "1", "0.5",
     "x", "\x00", "\ufeff", "é", "distance_m", "left_m", "right_m", "avg_m", "time_s",
     "speed_mps", "tracks_separable", "truth_left_m"]
)  # fmt: skip


def _file(data: bytes | str) -> Path:
    folder = Path(tempfile.mkdtemp(prefix="road_id_prop_"))
    path = folder / "input.csv"
    if isinstance(data, str):
        path.write_text(data, encoding="utf-8", errors="surrogatepass")
    else:
        path.write_bytes(data)
    return path


def _load_or_user_error(loader, data: bytes | str):
    try:
        return loader(_file(data))
    except UserError as exc:
        assert str(exc) and "\n" not in str(exc).strip()  # one line for the CLI
        return None


garbled = st.lists(TOKENS, max_size=60).map("".join)
profile_text = st.builds(
    lambda head, rows: head + "".join(rows),
    st.sampled_from(["distance_m,left_m,right_m\n", "distance_m,avg_m\n", "distance_m,x\n"]),
    st.lists(st.lists(TOKENS, max_size=6).map(lambda t: "".join(t) + "\n"), max_size=8),
)


@FAST
@given(st.one_of(st.binary(max_size=400), garbled, profile_text))
def test_any_content_loads_or_is_a_user_error(data):
    for loader in (read_numeric_csv, read_profile_csv, read_road_csv):
        table = _load_or_user_error(loader, data)
        if loader is read_profile_csv and table is not None:
            d = table.distance_m
            assert np.all(np.isfinite(d)) and np.all(np.diff(d) > 0)
        if loader is read_road_csv and table is not None:
            # A simulator drives it: no hole may be in it.
            assert np.all(np.isfinite(table.left_m)) and np.all(np.isfinite(table.right_m))


finite = st.floats(-1e6, 1e6, allow_nan=False, width=64)
cells = st.one_of(finite, st.sampled_from([math.nan, math.inf, -math.inf]))


@FAST
@given(st.lists(st.tuples(cells, cells, cells), min_size=1, max_size=30))
def test_numeric_values_read_back_exactly_with_missing_values_where_they_were(rows):
    text = "a,b,c\n" + "".join(",".join(repr(v) for v in row) + "\n" for row in rows)
    table = read_numeric_csv(_file(text))
    got = np.column_stack([table.get(c) for c in "abc"])
    want = np.array(rows, dtype=float)
    assert np.array_equal(np.isnan(got), np.isnan(want))  # no NaN invented, none lost
    np.testing.assert_array_equal(got[~np.isnan(got)], want[~np.isnan(want)])


def _drive_text(rate_hz: float, n: int, bad: dict[tuple[int, int], float]) -> str:
    t = np.arange(n) / rate_hz
    cols = np.column_stack(
        [t, np.full(n, 20.0), 0.3 * np.sin(7.0 * t), 0.1 * np.cos(5.0 * t)]
    ).astype(object)
    for (i, j), value in bad.items():
        cols[i, j] = value
    head = "time_s,speed_mps,accel_z_mps2,pitch_acc_radps2\n"
    return head + "".join(",".join(repr(float(v)) for v in row) + "\n" for row in cols)


@FAST
@given(
    st.dictionaries(
        st.tuples(st.integers(0, 399), st.integers(0, 3)),  # (row, column)
        st.one_of(cells, st.floats(allow_nan=False)),
        max_size=6,
    )
)
def test_a_drive_with_random_bad_values_is_read_with_every_fault_counted(bad):
    try:
        drive = drive_from_table(read_numeric_csv(_file(_drive_text(200.0, 400, bad))))
    except UserError as exc:
        assert str(exc)
        return
    m = drive.measurements
    # What is kept as valid is finite; every non-finite input value was noticed and said.
    assert np.all(np.isfinite(m.body_acc[m.valid][:, [0, 2]]))
    assert np.all(np.isfinite(m.speed_mps)) and np.all(np.isfinite(m.time_s))
    g = m.gaps
    stampless = {i % 400 for (i, j), v in bad.items() if j == 0 and not math.isfinite(v)}
    nonfinite = {
        j for (i, j), v in bad.items() if not math.isfinite(v) and j and i not in stampless
    }
    if stampless:  # a time stamp: left out and said
        assert g.dropped_stamps and any("time stamp" in w for w in drive.warnings)
    if 1 in nonfinite:  # a speed: masked, the distance bridged, and said
        assert g.held_nonfinite and any("speed" in w for w in drive.warnings)
    if nonfinite & {2, 3}:  # an acceleration: masked and counted (identify's gap_warnings)
        assert g.invalid_samples


@FAST
@given(
    st.lists(
        st.tuples(finite, finite, st.floats(0, 1e3)),
        min_size=2,
        max_size=30,
    ),
    st.booleans(),
    st.lists(st.tuples(st.floats(-90, 90), st.floats(-180, 180), st.booleans()), min_size=30),
)
def test_an_estimate_csv_reads_back_as_the_profile_it_holds(rows, separable, places):
    z = np.array(rows, dtype=float)
    n = len(z)
    distance = 10.0 + 0.1 * np.arange(n)
    left = z[:, 0]
    right = z[:, 1] if separable else left
    est = ProfileEstimate(
        distance_m=distance,
        time_s=0.01 * np.arange(n),
        left_m=left,
        right_m=right,
        avg_m=0.5 * (left + right),
        sigma_left_m=z[:, 2],
        sigma_right_m=z[:, 2],
        sigma_avg_m=z[:, 2],
        method="test",
        tracks_separable=separable,
    )
    lat, lon, known = (np.array(c[:n]) for c in zip(*places))
    positions = Positions(
        np.where(known, lat, np.nan), np.where(known, lon, np.nan), np.full(n, np.nan)
    )
    path = _file("")
    write_estimate_csv(path, est, positions=positions)
    table = read_profile_csv(path)
    np.testing.assert_allclose(table.distance_m, distance, rtol=1e-8)
    np.testing.assert_allclose(table.columns["left_m"], left, rtol=1e-8, atol=1e-300)
    assert table.tracks_separable == separable
    if known.any():  # lat_deg/lon_deg to 1e-9 deg; empty cells (NaN) where not placed
        np.testing.assert_allclose(table.columns["lat_deg"], positions.lat_deg, atol=1e-9)
        np.testing.assert_allclose(table.columns["lon_deg"], positions.lon_deg, atol=1e-9)
        assert "nan" not in path.read_text() and "route_m" not in table.columns
    else:
        assert "lat_deg" not in table.columns


def test_a_spreadsheets_byte_order_mark_is_not_part_of_the_first_name():
    data = "\ufeffdistance_m,avg_m\n0,0.001\n0.25,0.002\n".encode()
    assert read_profile_csv(_file(data)).columns["avg_m"][1] == 0.002
    assert read_numeric_csv(_file(data)).has("distance_m")
