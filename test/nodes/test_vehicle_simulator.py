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

from msg_adapters import header_stamp_ns  # noqa: E402
from road_id.errors import UserError  # noqa: E402
from road_id.nodes.vehicle_simulator import VehicleSimulator, sensor_qos  # noqa: E402

pytestmark = pytest.mark.ros


@pytest.fixture
def ros():
    rclpy.init()
    yield
    rclpy.try_shutdown()


def test_publishes_at_the_set_rate_with_exact_stamps_and_clock(ros):
    sim = VehicleSimulator(parameter_overrides=[Parameter("length_m", value=2.0 * 80 / 3.6),
                                                Parameter("imu_rate_hz", value=1000.0),
                                                Parameter("publish_clock", value=True),
                                                Parameter("wait_for_subscribers", value=1),
                                                Parameter("qos_reliability", value="reliable")])
    listener = Node("listener")
    stamps, arrivals, clocks = [], [], []
    listener.create_subscription(Imu, "imu/data_raw", lambda m: (stamps.append(header_stamp_ns(m.header)),
                                                                 arrivals.append(time.monotonic())),
                                 sensor_qos(5000, "reliable"))
    listener.create_subscription(Clock, "/clock", lambda m: clocks.append(m.clock.sec * 10**9 + m.clock.nanosec), 100)
    ex = SingleThreadedExecutor()
    ex.add_node(listener)
    spinner = threading.Thread(target=ex.spin, daemon=True)
    spinner.start()
    start = time.monotonic()
    n = sim.run()
    wall = time.monotonic() - start
    time.sleep(0.5)
    ex.shutdown(timeout_sec=2)
    assert n == 2001 and len(stamps) == 2001
    dt = np.diff(stamps) * 1e-9
    np.testing.assert_allclose(dt, 1e-3, atol=1e-9)        # stamps carry exact simulated time
    # Deadline loop: the drive's 2 s of simulated time take 2 s of wall time (within 1 %), plus the
    # subscriber handshake the node waits for before it starts.
    duration = arrivals[-1] - arrivals[0]
    assert abs(duration - 2.0) <= 0.02, duration
    assert wall >= 2.0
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
