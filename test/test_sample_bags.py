"""The sample bags in bags/ (recorded by the pipeline): offline identification and live replay.

``bags/sample_c80``: 400 m of class C at 80 km/h, 5 % noise, zstd chunks, recorded by
``road-id demo --length-m 400 --seed 808 --time-scale 1 --name sample_c80 --compression zstd
--method grnn --bags-dir /tmp/newbags`` with an empty model cache (the recorder writes chunk
CRCs; the live identifier converts the IMU as ``road-id identify`` does, so its profile must
equal offline).
"""

from __future__ import annotations

import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from road_id.io.bag_drive import PROFILE_TOPIC, read_profile_topic
from road_id.io.bags import bag_info

SAMPLE = Path(__file__).resolve().parents[1] / "bags" / "sample_c80"


def test_the_sample_bag_is_small_and_complete():
    info = bag_info(SAMPLE)
    counts = {t.name: t.message_count for t in info.topics}
    assert counts["/imu/data_raw"] == 18001 and counts["/odom"] > 0 and counts["/road/truth"] > 0
    assert info.chunk_compression == "zstd"
    checked = bag_info(SAMPLE, verify=True)  # every chunk carries a CRC, and passes it
    assert checked.chunks >= 10 and checked.unchecked_chunks == 0 and checked.damage == ()
    assert sum(p.stat().st_size for p in SAMPLE.iterdir()) < 5e6


def test_offline_identification_of_the_bag_equals_what_the_live_node_published(
    micro_car, default_grnn
):
    from road_id.cli.inputs import identify_file

    result = identify_file(SAMPLE, micro_car, method="grnn", use_roll=False)
    live = read_profile_topic(SAMPLE, PROFILE_TOPIC)
    d = result.estimate.distance_m + result.distance_offset_m
    both = (live.distance_m > d[0]) & (live.distance_m < d[-1])
    live_avg = 0.5 * (live.left_m + live.right_m)
    offline = np.interp(live.distance_m[both], d, result.estimate.avg_m)
    rel = np.sqrt(np.mean((offline - live_avg[both]) ** 2) / np.mean(live_avg[both] ** 2))
    assert rel <= 1e-3
    assert result.scores["avg"].relative_rms_error <= 0.10  # the bag carries the truth


@pytest.mark.ros
@pytest.mark.slow
def test_playing_the_bag_into_a_live_identifier_reproduces_its_profile(default_grnn):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import PointCloud2

    from msg_adapters import cloud_to_profile
    from road_id.nodes.road_identifier import RoadIdentifier

    rclpy.init()
    try:
        node = RoadIdentifier(
            parameter_overrides=[
                Parameter("method", value="grnn"),  # what the bag was recorded with
                Parameter("qos_reliability", value="reliable"),
                Parameter("qos_depth", value=5000),
            ]
        )
        listener = Node("listener")
        clouds = []
        listener.create_subscription(
            PointCloud2, "road/profile", lambda m: clouds.append(cloud_to_profile(m)), 100
        )
        ex = SingleThreadedExecutor()
        ex.add_node(node)
        ex.add_node(listener)
        spinner = threading.Thread(target=ex.spin, daemon=True)
        spinner.start()
        play = subprocess.run(
            [
                sys.executable,
                "-m",
                "road_id.cli",
                "play",
                str(SAMPLE),
                "--rate",
                "2",
                "--topics",
                "/imu/data_raw",
                "/odom",
                "--wait-for-subscribers",
                "1",
                "--delay",
                "0.5",
                "--qos-depth",
                "20000",
            ],
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert play.returncode == 0, play.stderr
        deadline = time.monotonic() + 30
        while node.counts["received"] < 18001 and time.monotonic() < deadline:
            time.sleep(0.2)
        time.sleep(1.0)
        ex.shutdown(timeout_sec=2)
        assert node.counts["received"] == 18001, (play.stdout, node.counts)
        replay = (
            np.concatenate([c.distance_m for c in clouds]),
            np.concatenate([(c.left_m + c.right_m) / 2 for c in clouds]),
        )
        live = read_profile_topic(SAMPLE, PROFILE_TOPIC)
        live_avg = 0.5 * (live.left_m + live.right_m)
        both = (live.distance_m > replay[0][0]) & (live.distance_m < replay[0][-1])
        again = np.interp(live.distance_m[both], *replay)
        assert both.sum() > 2500
        assert (
            np.sqrt(np.mean((again - live_avg[both]) ** 2) / np.mean(live_avg[both] ** 2)) <= 1e-3
        )
    finally:
        rclpy.try_shutdown()


def test_report_from_the_bag(tmp_path):
    from road_id.cli import main
    from road_id.io.profile_csv import read_segments_csv

    assert main(["report", str(SAMPLE), "--out", str(tmp_path / "r")]) == 0
    est = read_segments_csv(tmp_path / "r" / "segments.csv")
    truth = read_segments_csv(tmp_path / "r" / "segments_truth.csv")
    assert len(est) == len(truth) == 3
    for e, t in zip(est, truth):
        assert abs(e.iri_m_per_km - t.iri_m_per_km) <= 0.10 * t.iri_m_per_km
    assert (tmp_path / "r" / "index.html").read_text().count("<img") >= 4
