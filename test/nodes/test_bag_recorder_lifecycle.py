"""bag_recorder as a managed (lifecycle) node.

With ``autostart`` false nothing is recorded until configure and activate (the ChangeState
service or the node's triggers); deactivate writes the open chunk out, cleanup closes the bag,
and a configure that cannot create the bag fails the transition with one log line.
"""

from __future__ import annotations

import errno
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

rclpy = pytest.importorskip("rclpy")

from lifecycle_msgs.msg import Transition  # noqa: E402
from lifecycle_msgs.srv import ChangeState, GetState  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.lifecycle import TransitionCallbackReturn  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from sensor_msgs.msg import Imu  # noqa: E402

from road_id.errors import UserError  # noqa: E402
from road_id.io.bags import bag_info, deserialize, read_messages  # noqa: E402
from road_id.io.bags.chunks import McapFile, iter_messages  # noqa: E402
from test.nodes import test_bag_recorder as base  # noqa: E402
from test.nodes.test_bag_recorder import TOPIC, make_imu, recorder, wait_for  # noqa: E402

pytestmark = pytest.mark.ros
SUCCESS = TransitionCallbackReturn.SUCCESS
ctx = base.ctx  # the fixtures of test_bag_recorder.py: a fresh context, a spinning executor
spin = base.spin


def on_disk(out: Path) -> int:
    """Messages in the complete chunks of the first file: what a reader (or a crash) sees."""
    with McapFile(out / "bag_0.mcap") as mfile:
        return sum(1 for _ in iter_messages(mfile, lambda d: None))


class Lifecycle:
    """Clients of the recorder's ChangeState and GetState services, made once and kept.

    A service may be discovered before its reply path is: GetState (idempotent) is retried.
    """

    def __init__(self, node: Node) -> None:
        self.change = node.create_client(ChangeState, "/bag_recorder/change_state")
        self.get = node.create_client(GetState, "/bag_recorder/get_state")

    def _call(self, client: Any, request: object, timeout: float) -> Any:
        assert client.wait_for_service(timeout_sec=10), f"no service {client.srv_name}"
        future = client.call_async(request)
        if not wait_for(future.done, timeout):
            client.remove_pending_request(future)
            return None
        return future.result()

    def set(self, transition: int) -> bool:
        request = ChangeState.Request()
        request.transition.id = transition
        response = self._call(self.change, request, 10.0)
        assert response is not None, "no answer from change_state"
        return response.success

    def state(self) -> str:
        for _ in range(10):
            if (response := self._call(self.get, GetState.Request(), 1.0)) is not None:
                return response.current_state.label
        raise AssertionError("no answer from get_state")


def reliable_source(ctx: Context, n: int) -> tuple[Node, object]:
    source = Node("imu_source", context=ctx)
    qos = QoSProfile(depth=n, reliability=ReliabilityPolicy.RELIABLE)
    return source, source.create_publisher(Imu, "imu/data_raw", qos)


def test_without_autostart_nothing_is_recorded_until_configure_and_activate(
    ctx: Context, spin: Callable[..., None], tmp_path: Path
) -> None:
    n = 50
    out = tmp_path / "bag"
    source, pub = reliable_source(ctx, n)
    lc = Lifecycle(source)
    rec = recorder(ctx, out, topics=["imu/data_raw"], autostart=False)
    spin(source, rec)
    assert lc.state() == "unconfigured"
    for i in range(10):  # published before activate: not recorded
        pub.publish(make_imu(1000 + i))
    time.sleep(0.3)
    assert not out.exists() and rec.writer is None and pub.get_subscription_count() == 0

    assert lc.set(Transition.TRANSITION_CONFIGURE)
    assert lc.state() == "inactive"
    assert (out / "metadata.yaml").is_file() and (out / "bag_0.mcap").is_file()
    time.sleep(0.3)
    assert pub.get_subscription_count() == 0  # inactive: the bag is open, nothing subscribed

    assert lc.set(Transition.TRANSITION_ACTIVATE)
    assert lc.state() == "active"
    assert wait_for(lambda: pub.get_subscription_count() == 1)
    for i in range(n):
        pub.publish(make_imu(i))
    assert wait_for(lambda: rec.writer.topic_counts[TOPIC] == n)
    summary = rec.close()
    assert summary is not None and summary.topic_counts == {TOPIC: n}
    assert [deserialize(raw, t) for _, t, _, raw in read_messages(out)] == [
        make_imu(i) for i in range(n)
    ]


def test_deactivate_writes_the_open_chunk_and_cleanup_closes_the_bag(
    ctx: Context, spin: Callable[..., None], tmp_path: Path
) -> None:
    n, m = 30, 20
    out = tmp_path / "bag"
    source, pub = reliable_source(ctx, n)
    lc = Lifecycle(source)
    # chunk_interval_s 0: no idle flush, so only the deactivate can write the chunk out
    rec = recorder(ctx, out, topics=["imu/data_raw"], chunk_interval_s=0.0)
    spin(source, rec)
    assert wait_for(lambda: pub.get_subscription_count() == 1)
    for i in range(n):
        pub.publish(make_imu(i))
    assert wait_for(lambda: rec.writer.topic_counts[TOPIC] == n)
    assert on_disk(out) == 0  # all in the open chunk

    assert rec.trigger_deactivate() == SUCCESS
    assert on_disk(out) == n  # a reader of the open bag sees every message
    assert wait_for(lambda: pub.get_subscription_count() == 0)
    pub.publish(make_imu(999))  # inactive: not recorded
    time.sleep(0.2)

    assert rec.trigger_activate() == SUCCESS  # the same bag, appended to
    assert wait_for(lambda: pub.get_subscription_count() == 1)
    for i in range(n, n + m):
        pub.publish(make_imu(i))
    assert wait_for(lambda: rec.writer.topic_counts[TOPIC] == n + m)
    assert rec.trigger_deactivate() == SUCCESS
    assert rec.trigger_cleanup() == SUCCESS
    assert rec.writer is None and rec.summary.message_count == n + m
    info = bag_info(out)  # refuses an unclosed bag: this one is complete
    assert info.message_count == n + m and info.topic(TOPIC).message_count == n + m
    assert [deserialize(raw, t) for _, t, _, raw in read_messages(out)] == [
        make_imu(i) for i in range(n + m)
    ]
    # A second configure would overwrite the explicit output: refused, still unconfigured.
    assert rec.trigger_configure() == TransitionCallbackReturn.FAILURE
    assert "exists already" in str(rec.transition_error)
    assert lc.state() == "unconfigured"
    assert bag_info(out).message_count == n + m


def test_a_configure_into_an_unwritable_directory_fails_the_transition(
    ctx: Context, spin: Callable[..., None], tmp_path: Path, capfd: pytest.CaptureFixture
) -> None:
    (tmp_path / "file").write_text("not a directory\n")
    out = tmp_path / "file" / "bag"  # unwritable also for root: its parent is a file
    source = Node("client", context=ctx)
    lc = Lifecycle(source)
    rec = recorder(ctx, out, topics=["imu/data_raw"], autostart=False)
    spin(source, rec)
    assert not lc.set(Transition.TRANSITION_CONFIGURE)
    assert lc.state() == "unconfigured" and rec.writer is None
    assert "cannot create bag directory" in str(rec.transition_error)
    err = capfd.readouterr().err
    assert "configure failed: cannot create bag directory" in err and "Traceback" not in err
    # With autostart (ros2 run): the same reason as a UserError, which main prints in one line.
    with pytest.raises(UserError, match="cannot create bag directory"):
        recorder(ctx, out, topics=["imu/data_raw"])


@pytest.mark.slow
def test_the_real_executable_without_autostart_is_driven_by_the_lifecycle_services(
    ctx: Context, spin: Callable[..., None], tmp_path: Path
) -> None:
    n = 100
    out = tmp_path / "bag"
    source, pub = reliable_source(ctx, n)
    lc = Lifecycle(source)  # made before the process starts: discovered by the time it runs
    spin(source)
    proc = base._start_recorder(out, "autostart:=false")
    try:
        assert lc.state() == "unconfigured"
        assert not out.exists()
        assert lc.set(Transition.TRANSITION_CONFIGURE)
        assert lc.set(Transition.TRANSITION_ACTIVATE)
        assert wait_for(lambda: pub.get_subscription_count() == 1)
        for i in range(n):
            pub.publish(make_imu(i))
        assert pub.wait_for_all_acked(rclpy.duration.Duration(seconds=10))
        time.sleep(0.3)  # let the recorder's executor take the acknowledged samples
        # 'ros2 lifecycle set /bag_recorder shutdown' from active: the bag closes, exit 0
        assert lc.set(Transition.TRANSITION_ACTIVE_SHUTDOWN)
        output, _ = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, output
    assert f"{TOPIC}: {n}" in output and "Traceback" not in output
    assert bag_info(out).message_count == n
    assert [deserialize(raw, t) for _, t, _, raw in read_messages(out)] == [
        make_imu(i) for i in range(n)
    ]


def test_a_full_disk_at_deactivate_fails_the_transition_and_releases_the_bag(
    ctx: Context,
    spin: Callable[..., None],
    tmp_path: Path,
    capfd: pytest.CaptureFixture,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    n = 20
    out = tmp_path / "bag"
    source, pub = reliable_source(ctx, n)
    lc = Lifecycle(source)
    rec = recorder(ctx, out, topics=["imu/data_raw"], chunk_interval_s=0.0)
    spin(source, rec)
    assert wait_for(lambda: pub.get_subscription_count() == 1)
    for i in range(n):
        pub.publish(make_imu(i))
    assert wait_for(lambda: rec.writer.topic_counts[TOPIC] == n)

    def full_disk() -> None:  # what the file write raises on a full disk
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(rec.writer._current, "flush", full_disk)
    assert rec.trigger_deactivate() == TransitionCallbackReturn.ERROR
    assert lc.state() == "unconfigured" and rec.writer is None  # released by on_error
    assert rec.failure is not None  # main() ends the process with exit 1
    err = capfd.readouterr().err
    assert "deactivate failed: cannot write bag" in err and "No space left on device" in err
    assert "Traceback" not in err
