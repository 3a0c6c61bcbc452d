"""Parameters as ``ros2 param`` sees them, through the nodes' parameter services from another node.

A live change either takes effect or is refused with a reason (issue 11:
``set_parameters(speed_kmh=0.0, diagnostics_period_s=5.0)`` used to succeed and change nothing);
``describe`` shows descriptions, ranges and read-only flags; integer literals work for doubles.
"""

from __future__ import annotations

import threading

import pytest

rclpy = pytest.importorskip("rclpy")

from rcl_interfaces.msg import ParameterType  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.parameter_client import AsyncParameterClient  # noqa: E402

from road_id.nodes.road_identifier import RoadIdentifier  # noqa: E402
from road_id.nodes.vehicle_simulator import VehicleSimulator  # noqa: E402

pytestmark = pytest.mark.ros


@pytest.fixture
def served():
    """Start a node under test in an executor thread; yields (start(node) -> client, executor)."""
    rclpy.init()
    ex = SingleThreadedExecutor()
    tester = Node("param_tester")
    ex.add_node(tester)
    spinner = threading.Thread(target=ex.spin, daemon=True)
    nodes = []

    def start(node: Node) -> AsyncParameterClient:
        nodes.append(node)
        ex.add_node(node)
        if not spinner.is_alive():
            spinner.start()
        client = AsyncParameterClient(tester, node.get_name())
        assert client.wait_for_services(timeout_sec=10.0)
        return client

    yield start
    ex.shutdown(timeout_sec=2.0)
    for node in nodes:
        node.destroy_node()
    tester.destroy_node()
    rclpy.try_shutdown()


def _call(future, timeout_s: float = 10.0):
    done = threading.Event()
    future.add_done_callback(lambda _: done.set())
    assert done.wait(timeout_s), "no answer from the parameter service"
    return future.result()


def test_identifier_live_change_takes_effect_or_is_refused_with_a_reason(served):
    node = RoadIdentifier(
        parameter_overrides=[Parameter("method", value="kalman"), Parameter("speed_kmh", value=80)]
    )  # integer literal
    assert node.speed == pytest.approx(80 / 3.6)
    client = served(node)
    results = _call(
        client.set_parameters(
            [Parameter("speed_kmh", value=0.0), Parameter("diagnostics_period_s", value=5.0)]
        )
    ).results
    assert not results[0].successful and "restart the node" in results[0].reason
    assert node.speed == pytest.approx(80 / 3.6)  # refused: unchanged
    assert (
        results[1].successful and node.diag_timer.timer_period_ns == 5_000_000_000
    )  # took effect
    results = _call(
        client.set_parameters([Parameter("speed_kmh", value=50)])
    ).results  # integer literal
    assert results[0].successful and node.speed == pytest.approx(50 / 3.6)
    stored = _call(client.get_parameters(["speed_kmh"])).values[0]
    assert stored.type == ParameterType.PARAMETER_DOUBLE and stored.double_value == 50.0
    results = _call(client.set_parameters([Parameter("max_gap_s", value="long")])).results
    assert not results[0].successful and "max_gap_s must be a number" in results[0].reason
    results = _call(client.set_parameters([Parameter("use_roll", value=True)])).results
    assert not results[0].successful and "read-only" in results[0].reason


def test_describe_shows_descriptions_ranges_and_read_only(served):
    node = RoadIdentifier(parameter_overrides=[Parameter("method", value="kalman")])
    client = served(node)
    found = {
        d.name: d
        for d in _call(
            client.describe_parameters(["speed_kmh", "method", "qos_depth", "update_period_s"])
        ).descriptors
    }
    speed = found["speed_kmh"]
    assert "km/h" in speed.description and not speed.read_only
    assert (
        speed.floating_point_range[0].from_value == 0.0
        and speed.floating_point_range[0].to_value == 500.0
    )
    assert found["method"].read_only and "kalman" in found["method"].additional_constraints
    assert found["qos_depth"].integer_range[0].from_value == 1 and found["qos_depth"].read_only
    assert found["update_period_s"].type == ParameterType.PARAMETER_DOUBLE


def test_simulator_refuses_what_it_cannot_change_and_applies_what_it_can(served):
    sim = VehicleSimulator(parameter_overrides=[Parameter("length_m", value=667)])
    client = served(sim)
    results = _call(
        client.set_parameters(
            [
                Parameter("speed_kmh", value=0.0),
                Parameter("diagnostics_period_s", value=5.0),
                Parameter("time_scale", value=2),
            ]
        )
    ).results
    assert not results[0].successful and "read-only" in results[0].reason
    assert sim.p["speed_kmh"] == 80.0 and sim.stream.speed_mps == pytest.approx(80 / 3.6)
    assert results[1].successful and sim.p["diagnostics_period_s"] == 5.0
    assert results[2].successful and sim.p["time_scale"] == 2.0
