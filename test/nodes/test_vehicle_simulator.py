"""vehicle_simulator node: real-time rate from the deadline loop, stamps, /clock, refusals."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import Imu  # noqa: E402

from msg_adapters import diagnostic_statuses, header_stamp_ns  # noqa: E402
from road_id.errors import UserError  # noqa: E402
from road_id.nodes.vehicle_simulator import VehicleSimulator, sensor_qos  # noqa: E402

pytestmark = pytest.mark.ros


@pytest.fixture
def ros():
    rclpy.init()
    yield
    rclpy.try_shutdown()


def test_publishes_at_the_set_rate_with_exact_stamps_and_clock(ros):
    sim = VehicleSimulator(
        parameter_overrides=[
            Parameter("length_m", value=2.0 * 80 / 3.6),
            Parameter("imu_rate_hz", value=1000.0),
            Parameter("publish_clock", value=True),
            Parameter("wait_for_subscribers", value=1),
            Parameter("qos_reliability", value="reliable"),
        ]
    )
    listener = Node("listener")
    stamps, clocks = [], []
    listener.create_subscription(
        Imu,
        "imu/data_raw",
        lambda m: stamps.append(header_stamp_ns(m.header)),
        sensor_qos(5000, "reliable"),
    )
    listener.create_subscription(
        Clock, "/clock", lambda m: clocks.append(m.clock.sec * 10**9 + m.clock.nanosec), 100
    )
    ex = SingleThreadedExecutor()
    ex.add_node(listener)
    spinner = threading.Thread(target=ex.spin, daemon=True)
    spinner.start()
    published_at = []
    publish = sim._publish_sample

    def timed(*args):
        published_at.append(time.monotonic())
        publish(*args)

    sim._publish_sample = timed
    diags = _capture(sim.pub_diag)
    start = time.monotonic()
    n = sim.run()
    wall = time.monotonic() - start
    time.sleep(0.5)
    ex.shutdown(timeout_sec=2)
    assert n == 2001 and len(stamps) == 2001
    dt = np.diff(stamps) * 1e-9
    np.testing.assert_allclose(dt, 1e-3, atol=1e-9)  # stamps carry exact simulated time
    # Deadline loop: the drive's 2 s of simulated time take 2 s of wall time, plus the subscriber
    # handshake the node waits for before it starts. Behind the schedule by more than lag_warn_s
    # only on a machine too loaded to keep up, and then its diagnostics say so.
    duration = published_at[-1] - published_at[0]
    assert duration >= 1.95 and wall >= 2.0  # paced (free-running, 2001 samples take ~0.4 s)
    warned = any(diagnostic_statuses(m)[0].level == "WARN" for m in diags)
    assert duration <= 2.0 + float(sim.p["lag_warn_s"]) or warned, duration
    assert clocks and clocks[-1] == stamps[-1]
    sim.destroy_node()
    listener.destroy_node()


def test_refuses_bad_parameters_with_a_reason(ros):
    with pytest.raises(UserError, match="noise must be >= 0; < 1"):
        VehicleSimulator(parameter_overrides=[Parameter("noise", value=2.0)])
    with pytest.raises(UserError, match="unknown ISO 8608 road class 'Z'"):
        VehicleSimulator(parameter_overrides=[Parameter("road_class", value="Z")])
    sim = VehicleSimulator()
    result = sim.set_parameters([Parameter("speed_kmh", value=50.0)])[0]
    assert not result.successful and "read-only" in result.reason
    sim.destroy_node()


def _capture(pub) -> list:
    sent = []
    pub.publish = sent.append
    return sent


def test_warns_when_it_falls_behind_real_time(ros):
    sim = VehicleSimulator(
        parameter_overrides=[
            Parameter("length_m", value=1.5 * 80 / 3.6),
            Parameter("diagnostics_period_s", value=0.2),
        ]
    )
    diags = _capture(sim.pub_diag)
    publish = sim._publish_sample

    def slow(*args):  # 2 ms per sample at 1 kHz: the 8 kHz case on a loaded machine
        publish(*args)
        time.sleep(0.002)

    sim._publish_sample = slow
    sim.run()
    statuses = [diagnostic_statuses(m)[0] for m in diags]
    behind = [s for s in statuses if s.level == "WARN" and "falling behind real time" in s.message]
    assert behind
    assert float(behind[-1].values["real_time_factor"]) < 0.8
    assert statuses[-1].level == "WARN" and statuses[-1].message.startswith("drive finished at 0.")
    sim.destroy_node()


def test_keeps_ok_when_it_keeps_up(ros):
    sim = VehicleSimulator(
        parameter_overrides=[
            Parameter("length_m", value=1.5 * 80 / 3.6),
            Parameter("imu_rate_hz", value=100.0),
            Parameter("diagnostics_period_s", value=0.2),
        ]
    )
    diags = _capture(sim.pub_diag)
    sim.run()
    levels = [diagnostic_statuses(m)[0].level for m in diags]
    assert len(levels) >= 5 and set(levels) == {"OK"}
    sim.destroy_node()


def test_covariances_come_from_the_known_noise(ros):
    sim = VehicleSimulator(
        parameter_overrides=[
            Parameter("length_m", value=0.2 * 80 / 3.6),
            Parameter("noise", value=0.05),
        ]
    )
    imus, odoms = _capture(sim.pub_imu), _capture(sim.pub_odom)
    sim.run()
    std = sim.stream.noise_std
    acc = np.array(imus[0].linear_acceleration_covariance).reshape(3, 3)
    gyro = np.array(imus[0].angular_velocity_covariance).reshape(3, 3)
    np.testing.assert_allclose(np.diag(acc), np.maximum(std["specific_force"] ** 2, 1e-12))
    np.testing.assert_allclose(np.diag(gyro), np.maximum(std["gyro"] ** 2, 1e-12))
    assert acc[2, 2] > 1e-6 and np.all(
        acc - np.diag(np.diag(acc)) == 0
    )  # known, not "unknown" (zeros)
    assert imus[0].orientation_covariance[0] == -1.0  # no orientation estimate
    pose = np.array(odoms[0].pose.covariance).reshape(6, 6)
    assert pose[0, 0] > 0 and pose[2, 2] >= 1e6 and np.any(np.array(odoms[0].twist.covariance) > 0)
    sim.destroy_node()


def test_integer_literals_for_doubles_and_live_time_scale(ros):
    sim = VehicleSimulator(
        parameter_overrides=[Parameter("speed_kmh", value=80), Parameter("length_m", value=667)]
    )
    assert sim.p["speed_kmh"] == 80.0 and isinstance(sim.p["speed_kmh"], float)
    assert sim.stream.length_m == 667.0
    result = sim.set_parameters([Parameter("time_scale", value=4)])[0]
    assert result.successful and sim.p["time_scale"] == 4.0 and sim._rescale.is_set()
    result = sim.set_parameters([Parameter("time_scale", value=0.0)])[0]
    assert not result.successful and "time_scale must be > 0" in result.reason
    assert sim.p["time_scale"] == 4.0
    with pytest.raises(UserError, match="seed must be of type integer"):
        VehicleSimulator(parameter_overrides=[Parameter("seed", value=1.5)])
    sim.destroy_node()


def test_road_csv_with_only_an_average_track_or_a_nan(ros, tmp_path):
    x = np.arange(0.0, 300.0, 0.05)
    avg = tmp_path / "avg.csv"
    avg.write_text("distance_m,avg_m\n" + "".join(f"{d:.2f},{0.01 * np.sin(d):.6f}\n" for d in x))
    sim = VehicleSimulator(
        parameter_overrides=[
            Parameter("road_csv", value=str(avg)),
            Parameter("length_m", value=50.0),
        ]
    )
    chunk = sim.stream.next_chunk(100)
    assert np.all(np.isfinite(chunk.specific_force))
    sim.destroy_node()
    bad = tmp_path / "nan.csv"
    bad.write_text(
        "distance_m,elevation_m\n"
        + "".join(f"{d:.2f},{'nan' if i == 50 else '0.0'}\n" for i, d in enumerate(x))
    )
    with pytest.raises(UserError, match="nan.csv: .*non-finite"):
        VehicleSimulator(parameter_overrides=[Parameter("road_csv", value=str(bad))])
