"""The three nodes as separate processes: 60 s of 1 kHz IMU through simulator -> identifier -> bag.

The ROS graph is isolated by test/conftest.py (unique ROS_DOMAIN_ID, localhost discovery), which
the node processes inherit.
"""

from __future__ import annotations

import numpy as np
import pytest

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def test_sixty_seconds_at_1khz_through_three_processes(tmp_path, default_grnn):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    from road_id.cli.demo_run import DemoConfig, run_demo
    from road_id.identification.identify import build_identifier
    from road_id.io.bag_drive import PROFILE_TOPIC, read_profile_topic
    from road_id.io.bags import bag_info
    from road_id.model.vehicle import load_vehicle

    speed = 80.0
    length = 60.0 * speed / 3.6  # 60 s of driving
    figures = run_demo(
        DemoConfig(
            length_m=length,
            speed_kmh=speed,
            time_scale=1.0,
            bags_dir=tmp_path,
            name="run",
            seed=4242,
        ),
        say=lambda *_: None,
    )
    bag = tmp_path / "run"
    counts = {t.name: t.message_count for t in bag_info(bag).topics}
    published = int(round(60.0 * 1000)) + 1
    assert counts["/imu/data_raw"] == published  # every published IMU message is in the bag
    assert counts["/body/accel"] == published
    live = read_profile_topic(bag, PROFILE_TOPIC)
    steps = np.diff(live.distance_m)
    assert np.all(steps > 0) and steps.max() < 0.11  # the profile came continuously, no holes
    # The profile covers the drive but its ends: the last point is published the default
    # identifier's latency after the front axle passed it (12.3 s, 272 m at 80 km/h, for the
    # smoother-based default; the drive ends there), the first no later than a learned window's
    # 3 s past, plus the filter edges and the last update period.
    u = speed / 3.6
    identifier = build_identifier(load_vehicle(), source="imu", input_rate_hz=1000.0)
    latency_m = identifier.stream(1000.0, 0.1, 0.5).latency_s(u) * u
    assert live.distance_m[-1] > length - latency_m - 40.0
    assert live.distance_m[0] < 3.0 * u + 20.0
    assert figures["relative_rms_error"] <= 0.10 and figures["correlation"] >= 0.99
    assert figures["offline_vs_live"] <= 1e-3  # road-id identify BAG == the live node
    assert figures["hri_within_10pct"] >= 0.9
    # The drive follows the default route with GPS: segment ends snapped onto it, within the
    # fixes' error (3.6 m RMS per fix; docs/fleet.md section 1 measures 2.5 m RMS).
    assert counts["/fix"] == int(60.0 * 10) + 1
    assert figures["positioned_ends"] >= 10 and figures["position_rms_m"] < 6.0
    # The bag opens with the mcap library's ROS 2 decoder too (what Foxglove uses).
    mcap_file = next(bag.glob("*.mcap"))
    with mcap_file.open("rb") as handle:
        reader = make_reader(handle, decoder_factories=[DecoderFactory()])
        first = next(reader.iter_decoded_messages(topics=["/imu/data_raw"]))
    assert first.decoded_message.header.frame_id == "imu_link"
    assert abs(first.decoded_message.linear_acceleration.z - 9.80665) < 2.0
