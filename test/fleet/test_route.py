"""Routes: GeoJSON reading, distance along <-> latitude/longitude, GPS fixes and placement."""

from __future__ import annotations

import json

import numpy as np
import pytest

from road_id.cli import main
from road_id.cli.inputs import load_drive
from road_id.errors import UserError
from road_id.fleet.placement import place_on_route
from road_id.io.drives import Fixes
from road_id.io.route import read_route, route_from_geojson
from road_id.model.route import EARTH_RADIUS_M, GpsModel, gps_fixes, stations
from road_id.series import trapezoid_distance


def _haversine_m(lat1, lon1, lat2, lon2):
    p1, p2 = np.radians(lat1), np.radians(lat2)
    a = (
        np.sin((p2 - p1) / 2) ** 2
        + np.cos(p1) * np.cos(p2) * np.sin(np.radians(lon2 - lon1) / 2) ** 2
    )
    return 2 * EARTH_RADIUS_M * np.arcsin(np.sqrt(a))


def test_default_route_is_5_km_and_its_length_is_geodesic():
    route = read_route("default")
    geodesic = _haversine_m(
        route.lat_deg[:-1], route.lon_deg[:-1], route.lat_deg[1:], route.lon_deg[1:]
    ).sum()
    assert 4900 < route.length_m < 5100
    assert abs(route.length_m - geodesic) < 1e-4 * geodesic
    assert stations(route).size == int(route.length_m // 100)


def test_distance_and_position_round_trip():
    route = read_route("default")
    s = np.linspace(0, route.length_m, 777)
    lat, lon = route.position_at(s)
    back, off = route.locate(lat, lon)
    assert np.max(np.abs(back - s)) < 1e-3 and np.max(off) < 1e-3
    # A point 10 m to the left of the route is located at the same distance, 10 m off.
    heading = route.heading_at(np.array([1234.5]))
    east, north = route.plane_at(np.array([1234.5]))
    lat2, lon2 = route.from_plane(east - 10 * np.sin(heading), north + 10 * np.cos(heading))
    s2, off2 = route.locate(lat2, lon2)
    assert abs(s2[0] - 1234.5) < 0.05 and abs(off2[0] - 10.0) < 0.05


def test_bad_route_files(tmp_path):
    with pytest.raises(UserError, match="not valid JSON"):
        route_from_geojson("{nope", "r.geojson")
    point = json.dumps({"type": "Point", "coordinates": [8.5, 47.3]})
    with pytest.raises(UserError, match="expected a GeoJSON LineString"):
        route_from_geojson(point, "r.geojson")
    one = json.dumps({"type": "LineString", "coordinates": [[8.5, 47.3]]})
    with pytest.raises(UserError, match="at least two"):
        route_from_geojson(one, "r.geojson")
    bad = json.dumps({"type": "LineString", "coordinates": [[8.5, 147.3], [8.6, 47.3]]})
    with pytest.raises(UserError, match="latitude"):
        route_from_geojson(bad, "r.geojson")
    with pytest.raises(UserError, match="cannot read route"):
        read_route(tmp_path / "missing.geojson")


def test_gps_fixes_have_the_stated_error_and_placement_recovers_the_start():
    route = read_route("default")
    t = np.arange(0, 200.0, 0.01)
    speed = np.full(t.size, 20.0)
    odo = trapezoid_distance(t, speed)
    model = GpsModel()
    errors, offsets = [], []
    for seed in range(8):
        fix_t, lat, lon = gps_fixes(route, t, 500.0 + odo, model, seed)
        true_lat, true_lon = route.position_at(500.0 + np.interp(fix_t, t, odo))
        errors.append(_haversine_m(lat, lon, true_lat, true_lon))
        place = place_on_route(Fixes(fix_t, lat, lon), t, odo, route)
        offsets.append(np.sqrt(np.mean((place.route_m(odo) - 500.0 - odo) ** 2)))
        assert abs(place.scale - 1) < 0.01
    rms = np.sqrt(np.mean(np.concatenate(errors) ** 2))
    assert 0.5 * model.horizontal_rms_m < rms < 1.5 * model.horizontal_rms_m
    # The placement averages the wandering error down: under one fix's along-route error.
    along_rms = np.hypot(model.sigma_m, model.white_m)
    assert np.sqrt(np.mean(np.square(offsets))) < 0.8 * along_rms, offsets


def test_placement_refuses_a_drive_elsewhere():
    route = read_route("default")
    t = np.arange(0, 100.0, 0.01)
    odo = trapezoid_distance(t, np.full(t.size, 20.0))
    fix_t, lat, lon = gps_fixes(route, t, odo, GpsModel(), 0)
    with pytest.raises(UserError, match="not on route"):
        place_on_route(Fixes(fix_t, lat + 0.01, lon), t, odo, route)
    with pytest.raises(UserError, match="against the direction"):
        place_on_route(Fixes(fix_t, lat[::-1], lon[::-1]), t, odo, route)


def test_simulate_route_writes_positions_on_the_route(tmp_path, capsys):
    out = tmp_path / "d.csv"
    assert (
        main(
            [
                "simulate",
                "--route",
                "default",
                "--road-seed",
                "4",
                "--seed",
                "1",
                "--rate-hz",
                "200",
                "--length-m",
                "600",
                "--noise",
                "0.03",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    drive = load_drive(out)
    route = read_route("default")
    assert drive.fixes is not None and drive.fixes.time_s.size == 10 * 27 + 1
    s, off = route.locate(drive.fixes.lat_deg, drive.fixes.lon_deg)
    assert np.sqrt(np.mean(off**2)) < 2 * GpsModel().horizontal_rms_m
    odo = trapezoid_distance(drive.measurements.time_s, drive.measurements.speed_mps)
    along = s - np.interp(drive.fixes.time_s, drive.measurements.time_s, odo)
    assert abs(np.median(along)) < 5.0
    # Same road seed, other noise seed: the same road under the wheels.
    out2 = tmp_path / "d2.csv"
    assert (
        main(
            [
                "simulate",
                "--route",
                "default",
                "--road-seed",
                "4",
                "--seed",
                "2",
                "--rate-hz",
                "200",
                "--length-m",
                "600",
                "--noise",
                "0.03",
                "--out",
                str(out2),
            ]
        )
        == 0
    )
    a, b = load_drive(out), load_drive(out2)
    assert np.array_equal(a.truth_front, b.truth_front)
    assert not np.array_equal(a.measurements.body_acc, b.measurements.body_acc)
    assert main(["simulate", "--route", "default", "--length-m", "6000", "--out", str(out2)]) == 2
    assert "route is" in capsys.readouterr().err


def test_a_drive_without_position_is_placed_by_distance_with_a_warning(tmp_path, micro_car):
    from road_id.fleet.drive_segments import drive_segments
    from road_id.identification.identify import build_identifier
    from road_id.io.drives import read_drive_csv

    out = tmp_path / "d.csv"
    assert (
        main(
            [
                "simulate",
                "--route",
                "default",
                "--road-seed",
                "4",
                "--rate-hz",
                "200",
                "--length-m",
                "500",
                "--noise",
                "0.03",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    plain = tmp_path / "plain.csv"
    lines = out.read_text().splitlines()
    plain.write_text("\n".join(",".join(r.split(",")[:-2]) for r in lines) + "\n")
    drive = read_drive_csv(plain)
    assert drive.fixes is None
    result = drive_segments(
        drive, build_identifier(micro_car, method="kalman"), read_route("default"), trim_m=100.0
    )
    assert not result.placement.by_gps
    assert any("no GPS position: placed by distance only" in w for w in result.warnings)
    stations = [s.station for s in result.segments]  # the estimate ends before the drive does
    assert stations in ([1, 2], [1, 2, 3])
