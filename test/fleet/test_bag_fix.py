"""A bagged drive's ``fix`` topic places it on the route like a CSV's lat_deg, lon_deg."""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("rclpy")

from rclpy.serialization import serialize_message  # noqa: E402

from msg_adapters import OdometrySample, make_imu_msg, odometry_to_msg  # noqa: E402
from msg_adapters.navsatfix import fix_to_msg  # noqa: E402
from road_id.fleet.drive_segments import drive_segments  # noqa: E402
from road_id.fleet.simulate import route_road, simulate_route_drive  # noqa: E402
from road_id.identification.identify import build_identifier  # noqa: E402
from road_id.io.bag_drive import drive_from_bag  # noqa: E402
from road_id.io.bags.writer import BagWriter  # noqa: E402
from road_id.io.route import read_route  # noqa: E402

T0_NS = 1_765_000_000_000_000_000


def test_bag_with_fix_topic_is_placed_on_the_route(micro_car, tmp_path):
    route = read_route("default")
    road = route_road(route, 256e-6, 5, micro_car.wheelbase_m)
    run = simulate_route_drive(micro_car, route, road, 20.0, rate_hz=200.0, noise=0.03, seed=2,
                               start_m=1000.0, length_m=700.0)
    d = run.drive
    bag = tmp_path / "drive"
    with BagWriter(bag) as writer:
        writer.add_topic("/imu/data_raw", "sensor_msgs/msg/Imu")
        writer.add_topic("/odom", "nav_msgs/msg/Odometry")
        writer.add_topic("/fix", "sensor_msgs/msg/NavSatFix")
        for k in range(len(d)):
            ns = T0_NS + int(round(d.time_s[k] * 1e9))
            writer.write("/imu/data_raw", ns, serialize_message(
                make_imu_msg(ns, d.specific_force[k], d.gyro[k])))
            if k % 4 == 0:
                writer.write("/odom", ns, serialize_message(odometry_to_msg(
                    OdometrySample(ns, float(d.distance_m[k]), float(d.speed_mps[k])))))
        for t, lat, lon in zip(run.fix_time_s, run.lat_deg, run.lon_deg):
            ns = T0_NS + int(round(t * 1e9))
            writer.write("/fix", ns, serialize_message(fix_to_msg(ns, lat, lon)))
    drive = drive_from_bag(bag)
    assert drive.fixes is not None and drive.fixes.time_s.size == run.fix_time_s.size
    result = drive_segments(drive, build_identifier(micro_car, method="kalman"), route,
                            trim_m=100.0)
    assert result.placement.by_gps
    assert abs(result.placement.offset_m - 1000.0) < 8.0     # started 1000 m along the route
    assert [s.station for s in result.segments] == [12, 13, 14]   # 1200-1500 m after trimming
    assert np.all(np.isfinite([s.hri_m_per_km for s in result.segments]))
