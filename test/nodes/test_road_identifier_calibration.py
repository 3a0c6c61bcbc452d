"""road_identifier with calibrate:=true: the parameters, the calibration's status, nothing broken.

Convergence and the switch to the fitted car need kilometres of road; they are tested without
ROS on the same stream (test/identification/test_calibrating_stream.py). Here 400 m of road
go through the callbacks (deterministic, no DDS), as in test_road_identifier.py.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from rclpy.parameter import Parameter  # noqa: E402

from msg_adapters import LEVELS, make_imu_msg  # noqa: E402
from road_id.calibration.online import OnlineStatus  # noqa: E402
from road_id.errors import UserError  # noqa: E402
from road_id.model.simulation import DriveStream  # noqa: E402
from road_id.nodes.road_identifier import RoadIdentifier  # noqa: E402
from road_id.nodes.road_identifier_calibration import STATUS_NAME  # noqa: E402

pytestmark = pytest.mark.ros
U = 80 / 3.6


@pytest.fixture
def ros():
    rclpy.init()
    yield
    rclpy.try_shutdown()


def _node(**params) -> RoadIdentifier:
    params = {"method": "kalman", "speed_kmh": 80.0, **params}
    return RoadIdentifier(parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])


def _run(node: RoadIdentifier, c) -> list:
    out = []
    node._publish = lambda est, t: out.append(est)
    for i in range(len(c)):
        stamp = 1_000_000_000_000 + int(round(c.time_s[i] * 1e9))
        node._on_imu(make_imu_msg(stamp, c.specific_force[i], c.gyro[i], check_finite=False))
    node._flush_batch()
    return out


def _diagnostics(node: RoadIdentifier) -> dict:
    sent = []
    node.pub_diag = SimpleNamespace(publish=sent.append)
    node._publish_diagnostics()
    return {s.name: s for s in sent[-1].status}


def test_calibrate_is_a_read_only_parameter_with_its_tuning(ros):
    node = _node()
    assert node.get_parameter("calibrate").value is False
    assert node.calibration_statuses() == []  # off: no calibration status
    assert len(_diagnostics(node)) == 1
    result = node.set_parameters([Parameter("calibrate", value=True)])[0]
    assert not result.successful and "read-only" in result.reason
    node.destroy_node()
    with pytest.raises(UserError, match="calibration_window_m"):
        _node(calibrate=True, calibration_window_m=200.0)
    with pytest.raises(UserError, match="ridge is learned end to end and cannot follow the car"):
        _node(calibrate=True, method="ridge")  # refused before any model is loaded or trained
    tuned = _node(calibrate=True, calibration_refit_m=500.0, calibration_standstill_s=30.0)
    calibrator = tuned.identifier.stream.calibrator
    assert calibrator.refit_every_m == 500.0 and calibrator.reset_standstill_s == 30.0
    assert calibrator.layout.source == "imu"  # the IMU's own channels, as offline
    tuned.stop_worker()
    tuned.destroy_node()


def test_with_calibrate_the_profile_is_unchanged_until_a_fit_and_the_status_says_so(
    ros, micro_car
):
    s = DriveStream(micro_car, U, noise=0.05, seed=21, length_m=400.0)
    c = s.next_chunk(s.total_samples)
    plain = _node()
    calibrating = _node(calibrate=True)
    calibrating.start_worker()  # as the executable runs: identification off the callbacks
    out_plain, out_cal = _run(plain, c), _run(calibrating, c)
    plain.stop_worker()  # both publish their last stretch when they stop
    calibrating.stop_worker(timeout_s=120.0)  # identifies what is queued, ends the refit thread
    with pytest.raises(RuntimeError, match="shutdown"):
        calibrating._refits.submit(int)  # the refit thread is gone
    a = np.concatenate([e.avg_m for e in out_plain])
    b = np.concatenate([e.avg_m for e in out_cal])
    assert a.size > 500 and np.array_equal(a, b)  # the book car's profile, point for point
    stream = calibrating.identifier.stream
    assert stream.calibrator.window_distance_m > 0  # the chunks reached the calibrator
    status = _diagnostics(calibrating)[STATUS_NAME]
    values = {kv.key: kv.value for kv in status.values}
    assert status.level == LEVELS["WARN"]  # WARN: still collecting road
    assert values["state"] == "collecting" and values["car_in_use"] == "the book car"
    assert "identifying on the book car" in status.message
    # A failed refit is an ERROR, never OK; the car in use stays.
    stream.calibrator._status = OnlineStatus("failed", 900.0, None, "the road is too smooth")
    status = _diagnostics(calibrating)[STATUS_NAME]
    assert status.level == LEVELS["ERROR"] and "too smooth" in status.message
    for node in (plain, calibrating):
        node.destroy_node()
