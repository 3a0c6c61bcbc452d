"""A real IMU's drive in a bag, played into ``road_identifier``, gives ``road-id identify BAG``.

The drive: ~400 Hz, jittered stamps, dropped samples, the IMU off the centroid and turned, its
pose in the vehicle YAML (issue 8, item 5); as an IMU stream (``input: imu``) and as body
accelerations (``input: accel``). One play feeds two in-process nodes (a small ridge and
``kalman``); each one's ``road/profile`` is compared with the offline profile of the same bag
(:func:`road_id.cli.inputs.identify_file`, what ``road-id identify BAG`` runs).
"""

from __future__ import annotations

import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.serialization import serialize_message  # noqa: E402
from sensor_msgs.msg import PointCloud2  # noqa: E402

from msg_adapters import (  # noqa: E402
    OdometrySample,
    body_accel_msg,
    cloud_to_profile,
    make_imu_msg,
    odometry_to_msg,
)
from road_id.cli.inputs import identify_file  # noqa: E402
from road_id.identification.model_file import save_model  # noqa: E402
from road_id.identification.training import HELDOUT_SEED_BASE, TrainingSpec, train  # noqa: E402
from road_id.io.bags import BagWriter  # noqa: E402
from road_id.model.iso8608 import class_gd_n0  # noqa: E402
from road_id.model.road import make_profile  # noqa: E402
from road_id.model.simulation import simulate_drive  # noqa: E402
from road_id.model.vehicle import default_vehicle_file, load_vehicle  # noqa: E402

pytestmark = [pytest.mark.ros, pytest.mark.slow]
RATE_HZ = 401.3
T0_NS = 1_700_000_000_000_000_000
POSITION_M = (0.6, 0.3, 0.25)
ORIENTATION_RPY_RAD = (0.0, 0.03, 0.05)


@pytest.fixture(scope="module")
def posed(tmp_path_factory):
    """Write a vehicle YAML with the IMU 0.6 / 0.3 / 0.25 m off the centroid and turned."""
    text = default_vehicle_file().read_text()
    for key, value in (("position_m", POSITION_M), ("orientation_rpy_rad", ORIENTATION_RPY_RAD)):
        old = f"  {key}: [0.0, 0.0, 0.0]"
        assert text.count(old) == 1
        text = text.replace(old, f"  {key}: {list(value)}")
    path = tmp_path_factory.mktemp("vehicle") / "posed.yaml"
    path.write_text(text)
    vehicle = load_vehicle(path)
    assert vehicle.imu_pose.position_m == POSITION_M
    assert vehicle.imu_pose.orientation_rpy_rad == ORIENTATION_RPY_RAD
    return path, vehicle


@pytest.fixture(scope="module", params=["imu", "accel"])
def bag(request, posed, tmp_path_factory) -> tuple[str, Path, int]:
    """Write ~520 m at 70 km/h on class C to a bag: (layout, bag, number of input messages).

    /imu/data_raw (specific force and gyro rates at the IMU's pose) or /body/accel (centroid
    accelerations) at 401.3 Hz with 0.2 ms jitter and 1 % dropped, and /odom at 50 Hz.
    """
    layout = request.param
    _, vehicle = posed
    u, length, seed = 70 / 3.6, 520.0, HELDOUT_SEED_BASE + 88_000
    margin = vehicle.wheelbase_m + 5.0
    road = make_profile(class_gd_n0("C"), length + 2 * margin, seed=seed, x0_m=-margin)
    drive = simulate_drive(
        vehicle,
        road,
        u,
        duration_s=length / u,
        rate_hz=RATE_HZ,
        noise=0.04,
        seed=seed,
        start_m=0.0,
        jitter_s=2e-4,
        drop_fraction=0.01,
    )
    path = tmp_path_factory.mktemp("bag") / f"lossy_{layout}"
    odom_every = 1.0 / 50.0
    next_odom = 0.0
    with BagWriter(path) as writer:
        if layout == "imu":
            writer.add_topic("/imu/data_raw", "sensor_msgs/msg/Imu")
        else:
            writer.add_topic("/body/accel", "geometry_msgs/msg/AccelStamped")
        writer.add_topic("/odom", "nav_msgs/msg/Odometry")
        for i in range(len(drive)):
            t = float(drive.time_s[i])
            stamp = T0_NS + int(round(t * 1e9))
            if t >= next_odom:
                odo = OdometrySample(
                    stamp_ns=stamp,
                    distance_m=float(drive.distance_m[i]),
                    speed_mps=float(drive.speed_mps[i]),
                )
                writer.write("/odom", stamp, serialize_message(odometry_to_msg(odo)))
                next_odom += odom_every
            if layout == "imu":
                msg = make_imu_msg(stamp, drive.specific_force[i], drive.gyro[i])
                writer.write("/imu/data_raw", stamp, serialize_message(msg))
            else:
                msg = body_accel_msg(stamp, *drive.body_acc[i])
                writer.write("/body/accel", stamp, serialize_message(msg))
    return layout, path, len(drive)


def _ridge_file(vehicle, source: str, folder: Path) -> str:
    """Train a small ridge on simulated IMU signals at the YAML's IMU pose, or body signals."""
    spec = TrainingSpec(
        method="ridge", speeds_kmh=(65.0, 75.0), classes=("C",), length_m=400.0, source=source
    )
    return str(save_model(train(vehicle, spec), folder / f"ridge_{source}.npz"))


def _play(bag_path: Path, n_imu: int, nodes: list[Node]) -> None:
    """Play the bag (twice real time) into in-process nodes; return once all IMU came in."""
    executor = SingleThreadedExecutor()
    for node in nodes:
        executor.add_node(node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    play = subprocess.run(
        [
            sys.executable,
            "-m",
            "road_id.cli",
            "play",
            str(bag_path),
            "--rate",
            "2",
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
    while (
        any(n.counts["received"] < n_imu for n in nodes if hasattr(n, "counts"))
        and time.monotonic() < deadline
    ):
        time.sleep(0.2)
    time.sleep(1.0)
    executor.shutdown(timeout_sec=2)


def _relative_difference(clouds: list, offline) -> tuple[float, int]:
    """Relative RMS difference of the live axle average from the offline one, points compared."""
    d_live = np.concatenate([c.distance_m for c in clouds])
    live = np.concatenate([(c.left_m + c.right_m) / 2 for c in clouds])
    assert np.all(np.diff(d_live) > 0) and np.all(np.isfinite(live))
    d = offline.estimate.distance_m + offline.distance_offset_m
    both = (d_live > d[0]) & (d_live < d[-1])
    ref = np.interp(d_live[both], d, offline.estimate.avg_m)
    return float(np.sqrt(np.mean((live[both] - ref) ** 2) / np.mean(ref**2))), int(both.sum())


def test_a_bag_played_into_road_identifier_gives_the_offline_profile(posed, bag, tmp_path):
    yaml_path, vehicle = posed
    layout, bag_path, n_imu = bag
    ridge_file = _ridge_file(vehicle, "imu" if layout == "imu" else "body", tmp_path)
    common = [
        Parameter("input", value=layout),
        Parameter("vehicle_file", value=str(yaml_path)),
        Parameter("input_rate_hz", value=RATE_HZ),
        Parameter("qos_reliability", value="reliable"),
        Parameter("qos_depth", value=20000),
    ]
    rclpy.init()
    try:
        from road_id.nodes.road_identifier import RoadIdentifier

        runs = {
            "ridge": RoadIdentifier(
                parameter_overrides=[*common, Parameter("model_file", value=ridge_file)]
            ),
            "kalman": RoadIdentifier(
                parameter_overrides=[*common, Parameter("method", value="kalman")],
                cli_args=[
                    "--ros-args",
                    "-r",
                    "__node:=road_identifier_kalman",
                    "-r",
                    "road/profile:=road/profile_kalman",
                ],
            ),
        }
        listener = Node("listener")
        clouds: dict[str, list] = {"ridge": [], "kalman": []}
        for name, topic in (("ridge", "road/profile"), ("kalman", "road/profile_kalman")):
            listener.create_subscription(
                PointCloud2, topic, lambda m, k=name: clouds[k].append(cloud_to_profile(m)), 100
            )
        _play(bag_path, n_imu, [*runs.values(), listener])
        for node in runs.values():
            assert node.counts["received"] == n_imu and node.counts["errors"] == 0, node.counts
            assert node.counts["bridged"] > 0  # the dropped samples reached the resampler
    finally:
        rclpy.try_shutdown()
    offline = {
        "ridge": identify_file(bag_path, vehicle, model_path=ridge_file),
        "kalman": identify_file(bag_path, vehicle, method="kalman"),
    }
    rel = {}
    for name in runs:
        rel[name], n = _relative_difference(clouds[name], offline[name])
        print(
            f"{layout}, {name}: live vs offline relative RMS difference {rel[name]:.2e} "
            f"over {n} points"
        )
        assert n > 1500
    assert rel["ridge"] <= 1e-3
    # kalman: its priors (noise, road level) come from the record's first init_window_s, live as
    # offline (2.4e-4 measured on this bag with the time-stepped filter). With the fast
    # distance-stepped path, which leaves its steady state at every bridged sample, live and
    # offline differ by 5.1e-3 here: the node's resampling lattice comes from the first 2 s of
    # stamps, offline's from the whole record, so a few samples are bridged at other places.
    assert rel["kalman"] <= 1e-2
