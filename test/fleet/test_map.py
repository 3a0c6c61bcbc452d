"""road-id map: GeoJSON and GeoParquet that GIS tools read, an offline HTML map, privacy."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
import shapely
from shapely.geometry import shape

from road_id.cli import main
from road_id.cli.inputs import load_drive
from road_id.fleet.drive_segments import drive_segments
from road_id.fleet.stations import fixed_stations
from road_id.fleet.store import SegmentStore
from road_id.identification.identify import build_identifier
from road_id.io.route import read_route
from road_id.model.vehicle import load_vehicle
from test.fleet.conftest import simulate

CHROMIUM = "/usr/bin/chromium"


def _database(folder: Path, drives: list[Path], trim_m: float = 100.0) -> Path:
    route = read_route("default")
    identifier = build_identifier(load_vehicle(), method="kalman")
    db = folder / "segments.duckdb"
    with SegmentStore(db) as store:
        for i, path in enumerate(drives):
            result = drive_segments(load_drive(path), identifier, route, trim_m=trim_m)
            store.write_drive(f"d{i}", "v0", "digest", True, result)
        store.merge(fixed_stations(route))
    return db


@pytest.fixture(scope="module")
def exported(short_drives, tmp_path_factory):
    folder = tmp_path_factory.mktemp("map")
    db = _database(folder, short_drives[:2])
    assert main(["map", str(db), "--out", str(folder / "map")]) == 0
    with SegmentStore(db, read_only=True) as store:
        n = len(store.merged_rows())
    return folder / "map", n


def _on_route_distance(lon_lat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return read_route("default").locate(lon_lat[:, 1], lon_lat[:, 0])


def test_geojson_and_geoparquet_hold_every_station_on_the_route(exported):
    folder, n = exported
    collection = json.loads((folder / "segments.geojson").read_text())
    assert len(collection["features"]) == n >= 3
    for f in collection["features"]:
        geom = shape(f["geometry"])
        assert geom.geom_type == "LineString" and geom.is_valid
        p = f["properties"]
        assert p["hri_m_per_km"] > 0 and p["n_passes"] >= 1 and p["iso_class"] in "ABCDEFGH"
        s, off = _on_route_distance(np.array(f["geometry"]["coordinates"]))
        assert off.max() < 0.05  # the route itself, not a GPS trace
        assert s[0] == pytest.approx(p["start_m"], abs=0.05)
        assert s[-1] == pytest.approx(p["end_m"], abs=0.05)
    table = pq.read_table(folder / "segments.parquet")
    geo = json.loads(table.schema.metadata[b"geo"])
    assert geo["primary_column"] == "geometry" and geo["columns"]["geometry"]["encoding"] == "WKB"
    geoms = shapely.from_wkb(table.column("geometry").to_pylist())
    assert len(geoms) == n and all(g.geom_type == "LineString" for g in geoms)
    assert table.column("station").to_pylist() == [f["id"] for f in collection["features"]]


def test_html_map_loads_nothing_from_the_network(exported):
    page = (exported[0] / "index.html").read_text()
    assert not re.search(r"<script[^>]+src=", page)
    assert not re.search(r"<link[^>]+href=\"?https?:", page)
    assert "L.polyline" in page and "bindPopup" in page


@pytest.mark.slow
def test_html_map_shows_every_station_in_headless_chromium(exported, tmp_path):
    browser = CHROMIUM if os.access(CHROMIUM, os.X_OK) else shutil.which("chromium")
    if browser is None:
        message = f"{CHROMIUM} not found; run: bash tools/ensure_chromium.sh"
        if os.environ.get("CI"):
            pytest.fail(message)
        pytest.skip(message)
    folder, n = exported
    cmd = [
        browser,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        f"--user-data-dir={tmp_path / 'profile'}",
        "--virtual-time-budget=5000",
        "--dump-dom",
        (folder / "index.html").resolve().as_uri(),
    ]
    result = subprocess.run(
        cmd, capture_output=True, text=True, timeout=120, stdin=subprocess.DEVNULL
    )
    dom = result.stdout
    drawn = re.findall(r'<path class="leaflet-interactive"[^>]* d="M[^"]+"', dom)
    assert len(drawn) == n, f"{len(drawn)} of {n} stations drawn: {result.stderr[-1500:]}"
    assert f"{n} stations" in dom


def test_map_errors(tmp_path, capsys):
    assert main(["map", str(tmp_path / "none.duckdb"), "--out", str(tmp_path / "m")]) == 2
    assert "no such database" in capsys.readouterr().err
    with SegmentStore(tmp_path / "empty.duckdb"):
        pass
    assert main(["map", str(tmp_path / "empty.duckdb"), "--out", str(tmp_path / "m")]) == 2
    assert "no merged stations" in capsys.readouterr().err


def test_no_position_from_the_trimmed_stretches_in_database_or_exports(tmp_path):
    drive = simulate(tmp_path / "trip.csv", length_m=900, seed=41)
    db = _database(tmp_path, [drive], trim_m=200.0)
    assert main(["map", str(db), "--out", str(tmp_path / "map")]) == 0
    points = []
    with SegmentStore(db, read_only=True) as store:
        for row in store.con.execute(
            "SELECT start_lon_deg, start_lat_deg, end_lon_deg, end_lat_deg FROM segments"
        ).fetchall():
            points += [row[:2], row[2:]]
        for (g,) in store.con.execute("SELECT geometry_json FROM merged").fetchall():
            points += json.loads(g)
        # Times count from the first rated station, not from the trip's start: with the stations'
        # positions and the speed they would tell where it started.
        (t_first,) = store.con.execute("SELECT min(t_start_s) FROM segments").fetchone()
        assert t_first == 0.0
        # The stored profile (route distance, no coordinate) stays out of the trimmed stretches.
        start, dx, n = store.con.execute(
            "SELECT start_m, dx_m, n_samples FROM profiles"
        ).fetchone()
        columns = {
            c[0]
            for c in store.con.execute(
                "SELECT column_name FROM information_schema.columns"
            ).fetchall()
        }
    assert not {"lat_deg", "lon_deg", "fix_time_s"} & columns  # no raw track is stored
    collection = json.loads((tmp_path / "map" / "segments.geojson").read_text())
    for f in collection["features"]:
        points += f["geometry"]["coordinates"]
    for g in shapely.from_wkb(
        pq.read_table(tmp_path / "map" / "segments.parquet").column("geometry").to_pylist()
    ):
        points += list(g.coords)
    s, off = _on_route_distance(np.array(points, dtype=float))
    assert len(points) > 10 and off.max() < 0.05
    # The trip ran from route distance 0 to 900 m: nothing within 200 m of either end.
    assert s.min() >= 200.0 and s.max() <= 700.0
    end = start + dx * (n - 1)
    assert start >= 200.0 and end <= 700.0
    # Its ends lie on a 10 m grid, so they do not give away where the trimmed stretches end.
    assert abs(start / 10 - round(start / 10)) < 1e-6 and abs(end / 10 - round(end / 10)) < 1e-6
