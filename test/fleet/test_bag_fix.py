"""A bagged drive's ``fix`` topic places it on the route like a CSV's lat_deg, lon_deg."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("rclpy")

from road_id.fleet.drive_segments import drive_segments  # noqa: E402
from road_id.identification.identify import build_identifier  # noqa: E402
from road_id.io.bag_drive import drive_from_bag  # noqa: E402
from road_id.io.route import read_route  # noqa: E402
from test.fleet.conftest import write_route_bag  # noqa: E402


def test_bag_with_fix_topic_is_placed_on_the_route(micro_car, tmp_path):
    run = write_route_bag(tmp_path / "drive", micro_car, start_m=1000.0, length_m=700.0)
    drive = drive_from_bag(tmp_path / "drive")
    assert drive.fixes is not None and drive.fixes.time_s.size == run.fix_time_s.size
    result = drive_segments(
        drive, build_identifier(micro_car, method="kalman"), read_route("default"), trim_m=100.0
    )
    assert result.placement.by_gps
    assert abs(result.placement.offset_m - 1000.0) < 8.0  # started 1000 m along the route
    assert [s.station for s in result.segments] == [12, 13, 14]  # 1200-1500 m after trimming
    assert np.all(np.isfinite([s.hri_m_per_km for s in result.segments]))
