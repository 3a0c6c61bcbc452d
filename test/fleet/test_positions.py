"""road_id.fleet.positions: GPS fixes fused with odometry distance, against the true route."""

from __future__ import annotations

import numpy as np
import pytest

from road_id.fleet.positions import positions_at, tie_fixes
from road_id.io.route import read_route
from road_id.model.route import GpsModel, gps_fixes

U = 20.0  # m/s
GAP_S = 3.0


@pytest.fixture(scope="module")
def route():
    return read_route("default")


def _drive(
    route,
    model: GpsModel,
    seed: int,
    start_m: float = 200.0,
    duration_s: float = 150.0,
    scale: float = 1.0,
):
    """Return fixes along the route from ``start_m`` and odometry (50 Hz) reading ``scale`` x."""
    t = np.arange(0.0, duration_s, 0.02)
    fix_t, lat, lon = gps_fixes(route, t, start_m + U * t, model, seed)
    odom = np.column_stack([t, scale * U * t])
    return np.column_stack([fix_t, lat, lon]), odom


def _error_m(route, place, true_route_m: np.ndarray) -> np.ndarray:
    e, n = route.to_plane(place.lat_deg, place.lon_deg)
    te, tn = route.plane_at(true_route_m)
    return np.hypot(e - te, n - tn)


def test_local_fit_removes_white_error_and_the_route_fit_the_cross_track_one(route):
    white = GpsModel(sigma_m=0.0, white_m=1.0)  # white error only: what a local fit removes
    fixes, odom = _drive(route, white, seed=2)
    tied = tie_fixes(fixes, odom, GAP_S)
    odo = np.arange(10.0, U * 140.0, 7.0)
    raw = _error_m(route, positions_at(odo, tied, gap_s=GAP_S, method="raw"), 200.0 + odo)
    local = _error_m(route, positions_at(odo, tied, gap_s=GAP_S), 200.0 + odo)
    assert np.sqrt(np.mean(local**2)) < 0.4 * np.sqrt(np.mean(raw**2))
    fixes, odom = _drive(route, GpsModel(), seed=4, duration_s=230.0)  # the default receiver
    tied = tie_fixes(fixes, odom, GAP_S)
    odo = np.arange(10.0, U * 220.0, 50.0)
    rms = {}
    for method in ("raw", "local", "route"):
        place = positions_at(odo, tied, gap_s=GAP_S, method=method, route=route)
        rms[method] = np.sqrt(np.mean(_error_m(route, place, 200.0 + odo) ** 2))
        assert place.placed.all()
        np.testing.assert_allclose(place.route_m, 200.0 + odo, atol=5 * 3.6)
    assert rms["local"] < rms["raw"] and rms["route"] < 0.75 * rms["raw"], rms
    offline = positions_at(odo, tied, gap_s=GAP_S, method="route", route=route)
    on = route.locate(offline.lat_deg, offline.lon_deg)[1]
    assert np.all(on < 1e-6)  # snapped: on the polyline


def test_the_route_fit_takes_the_odometers_scale_error(route):
    exact = GpsModel(sigma_m=0.0, white_m=0.0)
    fixes, odom = _drive(route, exact, seed=0, scale=1.03)  # odometer reads 3 % long
    tied = tie_fixes(fixes, odom, GAP_S)
    odo = 1.03 * U * np.array([20.0, 70.0, 140.0])
    place = positions_at(odo, tied, gap_s=GAP_S, method="route", route=route)
    np.testing.assert_allclose(place.route_m, 200.0 + odo / 1.03, atol=1e-6)
    np.testing.assert_allclose(_error_m(route, place, 200.0 + odo / 1.03), 0.0, atol=1e-6)


@pytest.mark.parametrize("method", ["raw", "local", "route"])
def test_no_position_across_an_outage_and_no_fix_from_before_it(route, method):
    exact = GpsModel(sigma_m=0.0, white_m=0.0)
    fixes, odom = _drive(route, exact, seed=0)
    before = fixes[:, 0] < 50.0
    fixes[before, 1] += 30.0 / 111_000  # fixes before the outage 30 m north: another run
    gone = (fixes[:, 0] >= 50.0) & (fixes[:, 0] < 54.0)  # 4 s without a fix
    tied = tie_fixes(fixes[~gone], odom, GAP_S)
    odo = U * np.array([51.0, 53.0, 54.2, 60.0, 100.0])
    place = positions_at(odo, tied, gap_s=GAP_S, method=method, route=route)
    assert not place.placed[:2].any() and np.isnan(place.route_m[:2]).all()
    assert place.placed[2:].all()
    # Right after the outage only fixes after it count: nothing of the 30 m shift leaks in
    # (a few cm remain where a quadratic meets a corner of the polyline).
    np.testing.assert_allclose(_error_m(route, place, 200.0 + odo)[2:], 0.0, atol=0.1)


def test_off_route_fixes_fall_back_to_the_local_fit_without_route_distance(route):
    fixes, odom = _drive(route, GpsModel(sigma_m=0.0, white_m=0.3), seed=1)
    fixes[:, 1] += 0.01  # 1.1 km north of the route
    tied = tie_fixes(fixes, odom, GAP_S)
    odo = U * np.array([30.0, 90.0])
    snapped = positions_at(odo, tied, gap_s=GAP_S, method="route", route=route)
    local = positions_at(odo, tied, gap_s=GAP_S, method="local")
    assert np.isnan(snapped.route_m).all()
    np.testing.assert_array_equal(snapped.lat_deg, local.lat_deg)
    with pytest.raises(ValueError, match="needs a route"):
        positions_at(odo, tied, gap_s=GAP_S, method="route")
    with pytest.raises(ValueError, match="not one of"):
        positions_at(odo, tied, gap_s=GAP_S, method="kalman")


def test_identify_writes_the_position_of_every_point_of_a_drive_with_fixes(
    short_drives, tmp_path, route
):
    from road_id.cli import main
    from road_id.io.drive_csv import read_numeric_csv

    out = tmp_path / "est.csv"
    args = ["identify", str(short_drives[0]), "--method", "kalman", "--route", "default"]
    assert main([*args, "--out", str(out)]) == 0
    table = read_numeric_csv(out)
    d, route_m = table.get("distance_m"), table.get("route_m")
    lat, lon = table.get("lat_deg"), table.get("lon_deg")
    assert np.all(np.isfinite(lat)) and np.all(np.isfinite(route_m))  # fixes cover the drive
    tolerance = 5 * np.hypot(GpsModel().sigma_m, GpsModel().white_m)
    np.testing.assert_allclose(route_m, d, atol=tolerance)  # the drive starts at route 0
    along, offset = route.locate(lat, lon)
    np.testing.assert_allclose(along, route_m, atol=1e-3)
    assert np.all(offset < 1e-3)
    assert np.all(np.diff(route_m) > 0)  # one linear fit: route distance grows with distance
