"""road_identifier node: messages in, profile/roughness/diagnostics out; bad input handled.

Input robustness is tested by calling the subscription callbacks directly with crafted messages
(deterministic, no DDS timing); the publish path is tested through a real executor.
"""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from sensor_msgs.msg import PointCloud2  # noqa: E402

from msg_adapters import (  # noqa: E402
    OdometrySample,
    body_accel_msg,
    cloud_to_profile,
    make_imu_msg,
    odometry_to_msg,
)
from road_id.errors import UserError  # noqa: E402
from road_id.identification.model_based import BAND_MARGIN_M  # noqa: E402
from road_id.model.simulation import DriveStream  # noqa: E402
from road_id.nodes.road_identifier import RoadIdentifier  # noqa: E402

pytestmark = pytest.mark.ros
U = 80 / 3.6


@pytest.fixture
def ros():
    rclpy.init()
    yield
    rclpy.try_shutdown()


def _node(method: str = "ridge", **params) -> RoadIdentifier:
    overrides = [
        Parameter("method", value=method),
        *(Parameter(k, value=v) for k, v in params.items()),
    ]
    return RoadIdentifier(parameter_overrides=overrides)


@pytest.fixture(scope="module")
def ridge_model_file(tmp_path_factory, micro_car):
    from road_id.identification.model_file import save_model
    from road_id.identification.training import TrainingSpec, train

    model = train(
        micro_car,
        TrainingSpec(
            method="ridge",
            speeds_kmh=(80.0,),
            classes=("C",),
            length_m=600.0,
            # A short window: these drives are 250 m and mask stretches of them.
            window_s=(-1.5, 1.5),
        ),
    )
    return str(save_model(model, tmp_path_factory.mktemp("m") / "ridge.npz"))


def _drive(micro_car, length_m: float = 250.0, seed: int = 11):
    s = DriveStream(micro_car, U, noise=0.05, seed=seed, length_m=length_m)
    return s.next_chunk(s.total_samples)


def _feed_imu(node: RoadIdentifier, c, rows, t0_ns: int = 1_000_000_000_000) -> None:
    for i in rows:
        stamp = t0_ns + int(round(c.time_s[i] * 1e9))
        node._on_imu(make_imu_msg(stamp, c.specific_force[i], c.gyro[i], check_finite=False))


def _odom(
    node: RoadIdentifier, t0_ns: int, t_s: float, distance_m: float, speed_mps: float = U
) -> None:
    node._on_odom(
        odometry_to_msg(
            OdometrySample(
                stamp_ns=t0_ns + int(round(t_s * 1e9)), distance_m=distance_m, speed_mps=speed_mps
            )
        )
    )


def _collect(node: RoadIdentifier) -> list:
    published = []
    node._publish = lambda est, t: published.append(est)  # capture the stretches instead of DDS
    return published


def test_bad_parameters_are_refused_with_a_reason(ros):
    with pytest.raises(UserError, match="input must be one of imu, accel, got 'gps'"):
        _node(input="gps")
    node = _node("kalman")
    result = node.set_parameters([Parameter("update_period_s", value=-1.0)])[0]
    assert not result.successful and "out of range" in result.reason
    result = node.set_parameters([Parameter("update_period_s", value=0.0)])[0]
    assert not result.successful and "update_period_s must be > 0" in result.reason
    result = node.set_parameters([Parameter("method", value="grnn")])[0]
    assert not result.successful and "read-only" in result.reason
    assert node.identifier.update_s == 0.25  # nothing refused took effect
    node.destroy_node()


def test_imu_pose_parameters_override_the_yaml_and_are_checked(ros):
    node = _node(
        "kalman", imu_position_m=[0.6, 0.3, 0.25], imu_orientation_rpy_rad=[0.0, 0.0, 0.1]
    )
    assert node.vehicle.imu_pose.position_m == (0.6, 0.3, 0.25)
    assert node.converter.pose.orientation_rpy_rad == (0.0, 0.0, 0.1)
    result = node.set_parameters([Parameter("imu_position_m", value=[0.0, 0.0, 0.0])])[0]
    assert not result.successful and "read-only" in result.reason
    node.destroy_node()
    plain = _node("kalman")  # unset: the YAML's pose (the micro car's IMU at the centroid)
    assert plain.vehicle.imu_pose.position_m == (0.0, 0.0, 0.0)
    plain.destroy_node()
    with pytest.raises(UserError, match="imu_position_m must be three numbers"):
        _node("kalman", imu_position_m=[0.6, 0.3])
    with pytest.raises(UserError, match="imu_position_m: .* puts the IMU 10.00 m"):
        _node("kalman", imu_position_m=[10.0, 0.0, 0.0])
    with pytest.raises(UserError, match="imu_orientation_rpy_rad must be finite"):
        _node("kalman", imu_orientation_rpy_rad=[0.0, float("nan"), 0.0])


def test_imu_stream_gives_a_continuous_finite_profile(ros, micro_car, ridge_model_file):
    node = _node(model_file=ridge_model_file, speed_kmh=80.0)
    out = _collect(node)
    c = _drive(micro_car)
    _feed_imu(node, c, range(len(c)))
    node._flush_batch()
    d = np.concatenate([e.distance_m for e in out])
    assert d.size > 1000 and np.all(np.diff(d) > 0) and np.max(np.diff(d)) < 0.11
    for e in out:
        assert np.all(np.isfinite(e.avg_m)) and np.all(np.isfinite(e.sigma_avg_m))
    node.destroy_node()


def test_nan_samples_are_masked_and_counted_never_published(ros, micro_car, ridge_model_file):
    node = _node(model_file=ridge_model_file, speed_kmh=80.0)
    out = _collect(node)
    c = _drive(micro_car)
    c.specific_force[5000:5020, 2] = np.nan
    c.gyro[7000, 1] = np.inf
    _feed_imu(node, c, range(len(c)))
    node._flush_batch()
    assert node.counts["invalid"] > 0
    assert all(np.all(np.isfinite(e.avg_m)) for e in out)
    t_bad = 1000.0 + c.time_s[5000]
    times = np.concatenate([e.time_s for e in out])
    assert not np.any(np.abs(times - t_bad) < 0.5)
    node.destroy_node()


def test_out_of_order_backward_jump_and_gap(ros, micro_car, ridge_model_file):
    node = _node(model_file=ridge_model_file, speed_kmh=80.0)
    _collect(node)
    c = _drive(micro_car, 120.0)
    _feed_imu(node, c, range(0, 2000))
    _feed_imu(node, c, [1500])  # a stale sample
    assert node.counts["out_of_order"] == 1
    _feed_imu(
        node, c, range(2000, 2003), t0_ns=1_000_000_000_000 - 5_000_000_000
    )  # clock jumped back 5 s
    assert node.counts["resets"] == 1
    _feed_imu(node, c, range(2003, 2100), t0_ns=1_000_000_000_000 + 10_000_000_000)  # 10 s gap
    assert node.counts["resets"] == 2
    node.destroy_node()


def test_the_road_before_a_gap_and_at_stop_is_published_not_dropped(ros, micro_car):
    # kalman publishes ~12 s behind the input: before a gap, and when the node stops, that
    # stretch is final and must go out (it used to be dropped with the reset)
    node = _node("kalman", speed_kmh=80.0)
    out = _collect(node)
    c = _drive(micro_car, 300.0)
    half = len(c) // 2
    _feed_imu(node, c, range(half))
    _feed_imu(node, c, range(half, half + 3), t0_ns=1_000_000_000_000 + 10_000_000_000)
    assert node.counts["resets"] == 1
    before_gap = np.concatenate([e.distance_m for e in out])
    # all but the band-pass margin at the record's end (nothing at all was published before)
    assert before_gap.max() > U * c.time_s[half - 1] - BAND_MARGIN_M - 5.0, before_gap.max()
    _feed_imu(node, c, range(half + 3, len(c)), t0_ns=1_000_000_000_000 + 10_000_000_000)
    n_before = len(out)
    node.stop_worker()
    after = np.concatenate([e.distance_m for e in out[n_before:]])
    assert after.size > 200  # the last stretch, published at stop
    for e in out:
        assert np.all(np.isfinite(e.avg_m)) and np.all(np.diff(e.distance_m) > 0)
    node.destroy_node()


def test_the_road_held_is_published_when_the_input_stops(ros, micro_car):
    # A bag ends: nothing more comes, the node does not stop. After idle_flush_s of silence the
    # road it holds (kalman: ~12 s behind the input) goes out, once; later input starts afresh.
    node = _node("kalman", speed_kmh=80.0, idle_flush_s=2.0)
    out = _collect(node)
    c = _drive(micro_car, 300.0)
    _feed_imu(node, c, range(len(c)))
    node._flush_batch()
    published = sum(len(e) for e in out)
    now = node.last_input_wall
    assert not node.check_idle(now + 1.9)  # not yet
    assert node.check_idle(now + 2.1)
    assert node.counts["resets"] == 1 and "no input for 2 s" in node.last_reset
    tail = np.concatenate([e.distance_m for e in out])
    assert tail.size > published + 200  # the held stretch, published without a stop
    assert tail.max() > U * c.time_s[-1] - BAND_MARGIN_M - 5.0
    assert np.all(np.diff(tail) > 0)  # nothing published twice
    assert not node.check_idle(now + 60.0)  # once per silence
    node.set_parameters([Parameter("idle_flush_s", value=0.0)])
    _feed_imu(node, c, range(0, 5), t0_ns=1_000_000_000_000 + 100_000_000_000)
    assert not node.check_idle(node.last_input_wall + 1e6)  # 0 disables it
    node.destroy_node()


def test_imu_waits_for_odometry_then_uses_its_distance(ros, micro_car, ridge_model_file):
    node = _node(model_file=ridge_model_file)
    out = _collect(node)
    c = _drive(micro_car)
    t0 = 1_000_000_000_000
    _feed_imu(node, c, range(0, 500))
    assert node.speed is None and len(node.pending) == 500 and node.counts["dropped"] == 0
    node._on_odom(odometry_to_msg(OdometrySample(stamp_ns=t0, distance_m=500.0, speed_mps=U)))
    assert not node.pending
    for start in range(500, len(c), 20):  # odometry at 50 Hz beside the 1 kHz IMU
        _odom(node, t0, c.time_s[start], 500.0 + c.distance_m[start])
        _feed_imu(node, c, range(start, min(start + 20, len(c))))
    node._flush_batch()
    d = np.concatenate([e.distance_m for e in out])
    assert d[0] > 500.0 and d[-1] < 500.0 + c.distance_m[-1]  # distances in the odom frame
    node.destroy_node()


def test_standstill_holds_without_new_road(ros, micro_car, ridge_model_file):
    node = _node(model_file=ridge_model_file, speed_kmh=80.0)
    out = _collect(node)
    c = _drive(micro_car, 150.0)
    node.speed = 0.0  # the car stands still: samples come in, no road passes under it
    _feed_imu(node, c, range(len(c)))
    node._flush_batch()
    assert sum(len(e) for e in out) == 0
    node.destroy_node()


def test_accel_input_through_dds_publishes_profile_clouds(ros, micro_car, ridge_model_file):
    # A reader history for the whole burst: on a loaded machine the executor falls behind 2 kHz.
    node = _node(
        model_file=ridge_model_file,
        speed_kmh=80.0,
        input="accel",
        qos_reliability="reliable",
        qos_depth=20_000,
    )
    feeder = Node("feeder")
    from geometry_msgs.msg import AccelStamped

    from road_id.nodes.vehicle_simulator import sensor_qos

    pub = feeder.create_publisher(AccelStamped, "body/accel", sensor_qos(5000, "reliable"))
    clouds = []
    feeder.create_subscription(
        PointCloud2, "road/profile", lambda m: clouds.append(cloud_to_profile(m)), 100
    )
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    ex.add_node(feeder)
    spinner = threading.Thread(target=ex.spin, daemon=True)
    spinner.start()
    deadline = time.monotonic() + 10
    while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
        time.sleep(0.05)
    c = _drive(micro_car, 200.0)
    for i in range(len(c)):
        pub.publish(
            body_accel_msg(1_000_000_000_000 + int(round(c.time_s[i] * 1e9)), *c.body_acc[i])
        )
        if i % 100 == 99:
            time.sleep(0.05)  # ~2 kHz: the rate a faster-than-real-time simulator would use
    deadline = time.monotonic() + 20
    while node.counts["received"] < len(c) and time.monotonic() < deadline:
        time.sleep(0.1)
    time.sleep(1.0)
    ex.shutdown(timeout_sec=2)
    assert node.counts["received"] == len(c)
    assert clouds and all(np.all(np.isfinite(p.left_m)) for p in clouds)
    assert (
        abs(clouds[0].half_track_m - micro_car.track_m / 2) < 1e-6 and clouds[0].frame_id == "odom"
    )
    node.destroy_node()
    feeder.destroy_node()
