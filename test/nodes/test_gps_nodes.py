"""GPS in the nodes: the simulator's ``fix`` along a route; the identifier's segment coordinates.

Messages are captured at the publishers and fed to the subscription callbacks directly (as in
test_road_identifier.py): deterministic, no DDS timing.
"""

from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from sensor_msgs.msg import NavSatFix  # noqa: E402

from msg_adapters import (  # noqa: E402
    OdometrySample,
    cloud_to_profile,
    diagnostic_statuses,
    header_stamp_ns,
    make_imu_msg,
    odometry_to_msg,
    roughness_from_msg,
)
from msg_adapters.navsatfix import fix_to_msg  # noqa: E402
from road_id.errors import UserError  # noqa: E402
from road_id.io.route import read_route  # noqa: E402
from road_id.model.route import GpsModel, gps_fixes  # noqa: E402
from road_id.model.simulation import DriveStream  # noqa: E402
from road_id.nodes.road_identifier import RoadIdentifier  # noqa: E402
from road_id.nodes.vehicle_simulator import VehicleSimulator  # noqa: E402

pytestmark = pytest.mark.ros
U = 80 / 3.6
T0_NS = 1_000_000_000_000
ROUTE_START_M = 300.0  # odometry distance = route distance; the drive starts 300 m along it
GPS = GpsModel()  # 2.5 m wandering + 0.5 m white per axis
SIGMA_M = math.hypot(GPS.sigma_m, GPS.white_m)  # per axis
TOLERANCE_M = 5 * SIGMA_M


@pytest.fixture
def ros():
    rclpy.init()
    yield
    rclpy.try_shutdown()


@pytest.fixture(scope="module")
def route():
    return read_route("default")


# --------------------------------------------------------------------------- vehicle_simulator
def _simulator(**params) -> VehicleSimulator:
    return VehicleSimulator(
        parameter_overrides=[
            Parameter("route", value="default"),
            Parameter("time_scale", value=50.0),
            *(Parameter(k, value=v) for k, v in (params or {}).items()),
        ]
    )


def _run(sim: VehicleSimulator) -> tuple[list, list]:
    fixes, odom = [], []
    sim.pub_fix.publish = fixes.append
    sim.pub_odom.publish = odom.append
    sim.run()
    return fixes, odom


def _odometry_at(odom: list, stamps_ns: np.ndarray) -> np.ndarray:
    t = np.array([header_stamp_ns(m.header) for m in odom], dtype=float)
    d = np.array([m.pose.pose.position.x for m in odom])
    return np.interp(stamps_ns.astype(float), t, d)


def test_simulator_fixes_lie_on_the_route_within_the_noise_at_the_gps_rate(ros, route):
    sim = _simulator(length_m=100.0)  # 4.5 s at 80 km/h
    assert sim.pub_fix.topic_name == "/fix"
    diags: list = []
    sim.pub_diag.publish = diags.append
    fixes, odom = _run(sim)
    assert dict(diagnostic_statuses(diags[-1])[0].values)["fixes_published"] == str(len(fixes))
    duration = sim.stream.length_m / U
    assert len(fixes) == math.floor(duration * 10.0 + 1e-9) + 1  # 10 Hz, first fix at t = 0
    stamps = np.array([header_stamp_ns(m.header) for m in fixes])
    np.testing.assert_allclose(np.diff(stamps), 100_000_000, atol=1)
    assert header_stamp_ns(odom[0].header) == stamps[0]  # one epoch for odom and fix
    m = fixes[0]
    assert m.header.frame_id == "gps" and m.status.status >= 0
    assert m.position_covariance_type == NavSatFix.COVARIANCE_TYPE_DIAGONAL_KNOWN
    np.testing.assert_allclose(m.position_covariance[[0, 4]], SIGMA_M**2)
    along, offset = route.locate([f.latitude for f in fixes], [f.longitude for f in fixes])
    error = np.hypot(along - _odometry_at(odom, stamps), offset)
    assert np.all(error < TOLERANCE_M)
    assert np.all(error > 0.0)  # the receiver's noise is there
    sim.destroy_node()


def test_noiseless_fixes_sit_exactly_at_the_odometry_distance(ros, route):
    sim = _simulator(length_m=40.0, gps_sigma_m=0.0, gps_white_m=0.0, gps_rate_hz=5.0)
    fixes, odom = _run(sim)
    assert len(fixes) == math.floor(40.0 / U * 5.0 + 1e-9) + 1
    stamps = np.array([header_stamp_ns(m.header) for m in fixes])
    along, offset = route.locate([f.latitude for f in fixes], [f.longitude for f in fixes])
    np.testing.assert_allclose(along, _odometry_at(odom, stamps), atol=1e-3)
    assert np.all(offset < 1e-3)
    sim.destroy_node()


def test_simulator_refuses_a_short_route_and_bad_gps_parameters(ros, tmp_path):
    with pytest.raises(UserError, match="route default is 4999.5 m long; length_m asks for 6000"):
        _simulator(length_m=6000.0)
    with pytest.raises(UserError, match="vehicle_simulator: parameter route: cannot read route"):
        _simulator(route=str(tmp_path / "missing.geojson"))
    with pytest.raises(UserError, match="gps_rate_hz must be at most imu_rate_hz"):
        _simulator(imu_rate_hz=5.0, gps_rate_hz=10.0)
    whole = _simulator()  # length_m 0: the whole route
    assert whole.stream.length_m == pytest.approx(read_route("default").length_m)
    result = whole.set_parameters([Parameter("route", value="")])[0]
    assert not result.successful and "read-only" in result.reason
    whole.destroy_node()
    plain = VehicleSimulator()  # no route (the default): no fix publisher
    assert plain.pub_fix is None and plain.count_publishers("fix") == 0
    plain.destroy_node()


# --------------------------------------------------------------------------- road_identifier
@pytest.fixture(scope="module")
def ridge_model_file(tmp_path_factory, micro_car):
    from road_id.identification.model_file import save_model
    from road_id.identification.training import TrainingSpec, train

    spec = TrainingSpec(
        method="ridge", speeds_kmh=(80.0,), classes=("C",), length_m=600.0, window_s=(-1.5, 1.5)
    )
    return str(save_model(train(micro_car, spec), tmp_path_factory.mktemp("m") / "ridge.npz"))


@pytest.fixture(scope="module")
def drive(micro_car):
    s = DriveStream(micro_car, U, noise=0.05, seed=3, length_m=250.0)
    return s.next_chunk(s.total_samples)


def _identify(
    model_file: str, c, route, fix_kept=None, diagnose_at_s=None, params=None
) -> tuple[list, list, list]:
    """Feed the drive (odometry 50 Hz, fixes 10 Hz where ``fix_kept(t)``); return segments.

    Also the /diagnostics statuses published at ``diagnose_at_s`` (simulated s) and the end,
    and the decoded road/profile messages.
    """
    node = RoadIdentifier(
        parameter_overrides=[
            Parameter("model_file", value=model_file),
            Parameter("segment_m", value=50.0),
            *(Parameter(k, value=v) for k, v in (params or {}).items()),
        ]
    )
    rough, diags, profiles = [], [], []
    node.pub_roughness.publish = rough.append
    node.pub_diag.publish = diags.append
    node.pub_profile.publish = lambda m: profiles.append(cloud_to_profile(m))
    fix_t, lat, lon = gps_fixes(route, c.time_s, ROUTE_START_M + c.distance_m, GPS, seed=5)
    j = 0
    for start in range(0, len(c), 20):
        t = float(c.time_s[start])
        sample = OdometrySample(
            stamp_ns=T0_NS + int(round(t * 1e9)),
            distance_m=ROUTE_START_M + float(c.distance_m[start]),
            speed_mps=U,
        )
        node._on_odom(odometry_to_msg(sample))
        while j < fix_t.size and fix_t[j] <= t + 1e-9:
            if fix_kept is not None and fix_kept(fix_t[j]):
                stamp = T0_NS + int(round(fix_t[j] * 1e9))
                node._on_fix(fix_to_msg(stamp, lat[j], lon[j], horizontal_sigma_m=SIGMA_M))
            j += 1
        for i in range(start, min(start + 20, len(c))):
            stamp = T0_NS + int(round(c.time_s[i] * 1e9))
            node._on_imu(make_imu_msg(stamp, c.specific_force[i], c.gyro[i]))
        if diagnose_at_s is not None and abs(t - diagnose_at_s) < 1e-9:
            node._publish_diagnostics()
    node._flush_batch()
    node._publish_diagnostics()
    assert sum(len(p) for p in profiles) == node.published_points  # split runs lose nothing
    node.destroy_node()
    segments = [s for m in rough for s in roughness_from_msg(m)[1]]
    assert len(segments) >= 3  # 350-400, 400-450, 450-500 m (the first is cut by the start)
    return segments, [diagnostic_statuses(m)[0] for m in diags], profiles


def _check_on_route(route, lat: float | None, lon: float | None, distance_m: float) -> None:
    assert lat is not None and lon is not None, f"no coordinates at {distance_m} m"
    along, offset = route.locate(lat, lon)
    assert abs(along[0] - distance_m) < TOLERANCE_M and offset[0] < TOLERANCE_M


def test_segments_carry_coordinates_on_the_route_near_their_distance(
    ros, ridge_model_file, drive, route
):
    segments, diags, profiles = _identify(ridge_model_file, drive, route, fix_kept=lambda t: True)
    for s in segments:
        _check_on_route(route, s.start_lat_deg, s.start_lon_deg, s.start_m)
        _check_on_route(route, s.end_lat_deg, s.end_lon_deg, s.end_m)
        assert s.start_route_m is None and s.end_route_m is None  # no route given
    assert diags[-1].level == "OK" and dict(diags[-1].values)["fixes"] == "113"
    # Every profile point is placed (fixes from t = 0 cover the whole drive), on the route
    # near its distance; no route given: no route_m.
    assert all(p.lat_deg is not None and p.route_m is None for p in profiles)
    d = np.concatenate([p.distance_m for p in profiles])
    along, offset = route.locate(
        np.concatenate([p.lat_deg for p in profiles]),
        np.concatenate([p.lon_deg for p in profiles]),
    )
    assert np.all(np.abs(along - d) < TOLERANCE_M) and np.all(offset < TOLERANCE_M)


def test_no_coordinates_without_fixes_nor_across_an_outage(ros, ridge_model_file, drive, route):
    segments, diags, profiles = _identify(ridge_model_file, drive, route)
    assert all(s.start_lat_deg is None and s.end_lat_deg is None for s in segments)
    assert all(p.lat_deg is None for p in profiles)
    assert "GPS" not in diags[-1].message  # no fix ever came: none is expected
    # GPS lost from 5.5 s to 9.5 s (route 422-511 m): ends in it are left out, not interpolated.
    segments, diags, profiles = _identify(
        ridge_model_file,
        drive,
        route,
        fix_kept=lambda t: not 5.5 <= t < 9.5,
        diagnose_at_s=9.0,
    )
    # Profile points: placed up to the last fix before the outage (5.4 s) and from the first
    # after it (9.5 s), never in between; a stretch is split where its coverage changes.
    last_before, first_after = ROUTE_START_M + U * 5.4, ROUTE_START_M + U * 9.5
    placed = [p for p in profiles if p.lat_deg is not None]
    bare = [p for p in profiles if p.lat_deg is None]
    for p in placed:
        assert np.all((p.distance_m <= last_before + 0.01) | (p.distance_m >= first_after - 0.01))
    d_bare = np.concatenate([p.distance_m for p in bare])
    assert d_bare.min() < last_before + 0.2 and d_bare.max() > first_after - 0.2
    assert np.all((d_bare > last_before - 0.01) & (d_bare < first_after + 0.01))
    by_start = {s.start_m: s for s in segments}
    _check_on_route(route, by_start[400.0].start_lat_deg, by_start[400.0].start_lon_deg, 400.0)
    assert by_start[400.0].end_lat_deg is None  # 450 m at 6.75 s
    assert by_start[450.0].start_lat_deg is None and by_start[450.0].end_lat_deg is None
    stale = diags[0]
    assert stale.level == "WARN" and "GPS fixes stale: newest is 3.6 s older" in stale.message


def test_identifier_ties_the_simulators_fixes_to_its_odometry_over_dds(
    ros, ridge_model_file, route
):
    ident = RoadIdentifier(
        parameter_overrides=[
            Parameter("model_file", value=ridge_model_file),
            Parameter("qos_reliability", value="reliable"),
        ]
    )
    fixed = RoadIdentifier(  # a fixed speed: no odometry distance to tie fixes to
        parameter_overrides=[
            Parameter("model_file", value=ridge_model_file),
            Parameter("speed_kmh", value=80.0),
        ]
    )
    assert "/fix" not in [sub.topic_name for sub in fixed.subscriptions]
    assert "/fix" in [sub.topic_name for sub in ident.subscriptions]
    fixed.destroy_node()
    sim = _simulator(
        length_m=60.0, time_scale=5.0, qos_reliability="reliable", wait_for_subscribers=1
    )
    ex = SingleThreadedExecutor()
    ex.add_node(ident)
    spinner = threading.Thread(target=ex.spin, daemon=True)
    spinner.start()
    sim.run()
    deadline = time.monotonic() + 10
    while ident.fixes.received < sim.fix_plan.published and time.monotonic() < deadline:
        time.sleep(0.05)
    ex.shutdown(timeout_sec=2)
    info = ident.get_subscriptions_info_by_topic("/fix")
    assert len(info) == 1 and info[0].topic_type == "sensor_msgs/msg/NavSatFix"
    assert sim.fix_plan.published == math.floor(60.0 / U * 10 + 1e-9) + 1
    assert ident.fixes.received == sim.fix_plan.published
    lat, lon = ident.fixes.position_at([10.0, 50.0])  # odometry distance = route distance
    for i, d in enumerate((10.0, 50.0)):
        _check_on_route(route, lat[i], lon[i], d)
    sim.destroy_node()
    ident.destroy_node()


def test_road_seed_drives_the_routes_own_road_whatever_the_noise_seed(ros, route):
    from msg_adapters import cloud_to_profile
    from road_id.fleet.simulate import route_road
    from road_id.model.iso8608 import class_gd_n0

    sim = _simulator(length_m=20.0, road_seed=7, seed=3)
    truth = []
    sim.pub_truth.publish = lambda m: truth.append(cloud_to_profile(m))
    _run(sim)
    d = np.concatenate([p.distance_m for p in truth])
    left = np.concatenate([p.left_m for p in truth])
    right = np.concatenate([p.right_m for p in truth])
    assert d[0] == 0.0 and d[-1] == pytest.approx(20.0, abs=0.03)
    road = route_road(route, class_gd_n0("C"), 7, sim.vehicle.wheelbase_m)  # simulate --route's
    want_left, want_right = road.at(d)
    np.testing.assert_allclose(left, want_left, atol=1e-6)  # float32 cloud
    np.testing.assert_allclose(right, want_right, atol=1e-6)
    assert np.std(left) > 1e-3  # a real road, not a flat one
    sim.destroy_node()
    with pytest.raises(UserError, match="road_seed needs a route"):
        VehicleSimulator(parameter_overrides=[Parameter("road_seed", value=7)])


def test_with_a_route_profile_points_are_snapped_onto_it_with_their_route_distance(
    ros, ridge_model_file, drive, route, tmp_path
):
    segments, _, profiles = _identify(
        ridge_model_file, drive, route, fix_kept=lambda t: True, params={"route": "default"}
    )
    for s in segments:
        _check_on_route(route, s.start_lat_deg, s.start_lon_deg, s.start_m)
        assert abs(s.start_route_m - s.start_m) < TOLERANCE_M
        assert abs(s.end_route_m - s.end_m) < TOLERANCE_M
    assert profiles and all(p.route_m is not None for p in profiles)
    d = np.concatenate([p.distance_m for p in profiles])
    route_m = np.concatenate([p.route_m for p in profiles])
    assert np.all(np.abs(route_m - d) < TOLERANCE_M)  # odometry distance = route distance here
    lat = np.concatenate([p.lat_deg for p in profiles])
    lon = np.concatenate([p.lon_deg for p in profiles])
    along, offset = route.locate(lat, lon)
    np.testing.assert_allclose(along, route_m, atol=1e-3)  # on the polyline at route_m
    assert np.all(offset < 1e-3)
    with pytest.raises(UserError, match="road_identifier: parameter route: cannot read route"):
        RoadIdentifier(
            parameter_overrides=[Parameter("route", value=str(tmp_path / "no.geojson"))]
        )
    with pytest.raises(UserError, match="position_method 'route' needs a route"):
        RoadIdentifier(parameter_overrides=[Parameter("position_method", value="route")])
