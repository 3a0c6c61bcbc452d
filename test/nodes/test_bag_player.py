"""bag_player node and ``road-id play``.

Every message in order with scaled timing, topic filter, start offset, loop, /clock, QoS from
the bag, refusals.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

rclpy = pytest.importorskip("rclpy")

from nav_msgs.msg import Odometry  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from rclpy.serialization import serialize_message  # noqa: E402
from rosbags.interfaces import (  # noqa: E402
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import Imu  # noqa: E402

from road_id.errors import ConfigError, UserError  # noqa: E402
from road_id.io.bags import BagWriter  # noqa: E402
from road_id.nodes.bag_player import BagPlayer, PlayOptions  # noqa: E402

pytestmark = pytest.mark.ros
T0 = 1_700_000_000_000_000_000
INF = QosTime(9223372036, 854775807)


def _qos(reliability: QosReliability) -> Qos:
    return Qos(
        QosHistory.UNKNOWN,
        0,
        reliability,
        QosDurability.VOLATILE,
        INF,
        INF,
        QosLiveliness.AUTOMATIC,
        INF,
        False,
    )


def _imu(i: int) -> Imu:
    msg = Imu()
    msg.header.frame_id = "imu_link"
    msg.linear_acceleration.z = float(i)
    return msg


def _odom(i: int) -> Odometry:
    msg = Odometry()
    msg.header.frame_id = "odom"
    msg.pose.pose.position.x = float(i)
    return msg


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Write a 2 s drive.

    /imu/data_raw 50 Hz (reliable offered), /odom 10 Hz (reliable), /imu/sensor 10 Hz offered
    best effort.
    """
    path = tmp_path_factory.mktemp("play") / "drive"
    with BagWriter(path) as writer:
        writer.add_topic("/imu/data_raw", "sensor_msgs/msg/Imu", [_qos(QosReliability.RELIABLE)])
        writer.add_topic("/odom", "nav_msgs/msg/Odometry", [_qos(QosReliability.RELIABLE)])
        writer.add_topic("/imu/sensor", "sensor_msgs/msg/Imu", [_qos(QosReliability.BEST_EFFORT)])
        for i in range(100):
            stamp = T0 + i * 20_000_000
            writer.write("/imu/data_raw", stamp, serialize_message(_imu(i)))
            if i % 5 == 0:
                writer.write("/odom", stamp, serialize_message(_odom(i // 5)))
                writer.write("/imu/sensor", stamp, serialize_message(_imu(i)))
    return path


@pytest.fixture
def ctx() -> Iterator[Context]:
    context = Context()
    rclpy.init(context=context)
    yield context
    rclpy.try_shutdown(context=context)


class Listener:
    """Subscribes reliably to /imu/data_raw, /odom and /clock; records publish times."""

    def __init__(self, ctx: Context) -> None:
        self.node = Node("listener", context=ctx)
        self.got: dict[str, list[tuple[float, object]]] = {
            "/imu/data_raw": [],
            "/odom": [],
            "/clock": [],
        }
        reliable = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        for topic, cls in (("/imu/data_raw", Imu), ("/odom", Odometry)):
            self.node.create_subscription(cls, topic, self._cb(topic), reliable)
        self.node.create_subscription(Clock, "/clock", self._cb("/clock"), 100)
        self.executor = SingleThreadedExecutor(context=ctx)
        self.executor.add_node(self.node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _cb(self, topic: str) -> Callable[[object, dict], None]:
        # the publisher's source timestamp (s): the player's timing, not this executor's lag
        return lambda msg, info: self.got[topic].append((info["source_timestamp"] * 1e-9, msg))

    def _spin(self) -> None:
        while not self._stop.is_set():
            self.executor.spin_once(timeout_sec=0.01)

    def values(self, topic: str) -> list[float]:
        if topic == "/odom":
            return [m.pose.pose.position.x for _, m in self.got[topic]]
        return [m.linear_acceleration.z for _, m in self.got[topic]]

    def wait_count(self, topic: str, n: int, timeout: float = 10.0) -> bool:
        deadline = time.monotonic() + timeout
        while len(self.got[topic]) < n and time.monotonic() < deadline:
            time.sleep(0.01)
        return len(self.got[topic]) >= n

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)
        self.executor.shutdown()
        self.node.destroy_node()


@pytest.fixture
def listener(ctx: Context) -> Iterator[Listener]:
    lst = Listener(ctx)
    yield lst
    lst.close()


def _player(ctx: Context, options: PlayOptions, listener: Listener) -> BagPlayer:
    player = BagPlayer(options, context=ctx)
    deadline = time.monotonic() + 10
    topics = [t for t in player.topics if t in listener.got] + (
        ["/clock"] if options.clock else []
    )
    while time.monotonic() < deadline and not all(
        player.publisher_for(t).get_subscription_count() >= 1 for t in topics
    ):
        time.sleep(0.01)
    return player


def test_plays_every_message_in_order_with_scaled_timing(ctx, listener, bag) -> None:
    player = _player(ctx, PlayOptions(bag, rate=10.0), listener)
    try:
        stats = player.play()
    finally:
        player.destroy_node()
    assert stats.published == {"/imu/data_raw": 100, "/odom": 20, "/imu/sensor": 20}
    assert stats.loops == 1 and not stats.stopped
    assert listener.wait_count("/imu/data_raw", 100) and listener.wait_count("/odom", 20)
    assert listener.values("/imu/data_raw") == [float(i) for i in range(100)]
    assert listener.values("/odom") == [float(i) for i in range(20)]
    # bag span 1.98 s at rate 10 -> 0.198 s; loose bounds, never a tight timing assert
    arrivals = [t for t, _ in listener.got["/imu/data_raw"]]  # publish times
    assert 0.5 * 0.198 < arrivals[-1] - arrivals[0] < 1.5 * 0.198
    assert 0.5 * 0.198 < stats.wall_s < 1.5 * 0.198
    # relative timing: odom i arrives after imu 5i - 1 was published, imu and odom interleave
    first_half = [t for t in arrivals if t < arrivals[0] + 0.099]
    assert 25 <= len(first_half) <= 75


def test_topic_filter_start_offset_and_qos_from_the_bag(ctx, listener, bag) -> None:
    player = _player(
        ctx, PlayOptions(bag, rate=20.0, topics=("odom",), start_offset_s=1.0), listener
    )
    try:
        assert player.topics == ["/odom"]  # relative name resolved, no other publisher made
        stats = player.play()
    finally:
        player.destroy_node()
    assert stats.published == {"/odom": 10}
    assert listener.wait_count("/odom", 10)
    assert listener.values("/odom") == [float(i) for i in range(10, 20)]
    assert listener.got["/imu/data_raw"] == []
    # QoS replays what the recorded publishers offered
    player = BagPlayer(PlayOptions(bag, topics=("/imu/sensor", "/odom")), context=ctx)
    try:
        by_topic = {t: player.get_publishers_info_by_topic(t) for t in player.topics}
        reliability = {
            t: [i.qos_profile.reliability for i in infos if i.node_name == "bag_player"]
            for t, infos in by_topic.items()
        }
    finally:
        player.destroy_node()
    assert reliability == {
        "/imu/sensor": [ReliabilityPolicy.BEST_EFFORT],
        "/odom": [ReliabilityPolicy.RELIABLE],
    }


def test_loop_replays_the_bag_and_clock_follows_bag_time(ctx, listener, bag) -> None:
    options = PlayOptions(
        bag, rate=10.0, loop=True, topics=("/odom",), clock=True, clock_rate_hz=100.0
    )
    player = _player(ctx, options, listener)
    try:
        stats = player.play(max_loops=3)
    finally:
        player.destroy_node()
    assert stats.loops == 3 and stats.published == {"/odom": 60}
    assert listener.wait_count("/odom", 60)
    assert listener.values("/odom") == [float(i) for i in range(20)] * 3
    # ~0.19 s per pass at 100 Hz: about 19 ticks per pass; count loosely
    assert 20 <= stats.clock_messages <= 120
    time.sleep(0.1)
    clock = [m.clock.sec * 1_000_000_000 + m.clock.nanosec for _, m in listener.got["/clock"]]
    assert len(clock) >= 10
    # bag time (not wall time), never past the last message played (odom 19 at 1.9 s)
    assert all(T0 <= c <= T0 + 1_900_000_000 for c in clock)
    first_pass = clock[:5]
    assert first_pass == sorted(first_pass)


def test_clock_with_each_message(ctx, listener, bag) -> None:
    player = _player(
        ctx,
        PlayOptions(bag, rate=20.0, topics=("/odom",), clock=True, clock_rate_hz=0.0),
        listener,
    )
    try:
        stats = player.play()
    finally:
        player.destroy_node()
    assert stats.clock_messages == 20
    assert listener.wait_count("/odom", 20)
    time.sleep(0.1)
    stamps = [m.clock.sec * 1_000_000_000 + m.clock.nanosec for _, m in listener.got["/clock"]]
    assert set(stamps) <= {T0 + k * 100_000_000 for k in range(20)}


def test_stop_event_ends_a_loop(ctx, bag) -> None:
    player = BagPlayer(PlayOptions(bag, rate=1.0, loop=True), context=ctx)
    stop = threading.Event()
    threading.Timer(0.2, stop.set).start()
    try:
        stats = player.play(stop)
    finally:
        player.destroy_node()
    assert stats.stopped and stats.loops == 0
    assert 0 < stats.published["/imu/data_raw"] < 100


@pytest.mark.parametrize(
    "options, field",
    [
        (dict(rate=0.0), "rate"),
        (dict(rate=-2.0), "rate"),
        (dict(start_offset_s=-1.0), "start_offset_s"),
        (dict(clock_rate_hz=-5.0), "clock_rate_hz"),
    ],
)
def test_bad_options_name_the_field(ctx, bag, options, field) -> None:
    with pytest.raises(ConfigError, match=field):
        BagPlayer(PlayOptions(bag, **options), context=ctx)


def test_missing_bag_and_unknown_topic_are_user_errors(ctx, bag, tmp_path) -> None:
    with pytest.raises(ConfigError, match="parameter 'bag'"):
        BagPlayer(context=ctx)
    with pytest.raises(UserError, match="not a bag directory"):
        BagPlayer(PlayOptions(tmp_path / "nothing"), context=ctx)
    with pytest.raises(UserError, match="/nope"):
        BagPlayer(PlayOptions(bag, topics=("/nope",)), context=ctx)


def test_cli_play(listener, bag, capsys) -> None:
    from road_id.cli import main as cli_main

    assert cli_main(["play", str(bag), "--rate", "20", "--topics", "/odom", "--delay", "2.0"]) == 0
    assert listener.wait_count("/odom", 20)
    assert listener.values("/odom") == [float(i) for i in range(20)]
    assert cli_main(["play", str(bag), "--rate", "0"]) == 2
    assert "rate" in capsys.readouterr().err


def test_a_damaged_chunk_is_skipped_with_a_warning_and_the_rest_played(
    ctx, listener, tmp_path: Path
) -> None:
    from mcap.reader import make_reader

    path = tmp_path / "damaged"
    with BagWriter(path, chunk_interval_s=0) as writer:
        writer.add_topic("/imu/data_raw", "sensor_msgs/msg/Imu", [_qos(QosReliability.RELIABLE)])
        for i in range(100):
            writer.write("/imu/data_raw", T0 + i * 1_000_000, serialize_message(_imu(i)))
            if i % 25 == 24:
                writer.flush()
    file = path / "damaged_0.mcap"
    with file.open("rb") as fh:
        chunks = sorted(
            make_reader(fh).get_summary().chunk_indexes, key=lambda c: c.chunk_start_offset
        )
    data = bytearray(file.read_bytes())
    data[chunks[1].chunk_start_offset + chunks[1].chunk_length // 2] ^= 0x10
    file.write_bytes(bytes(data))
    player = _player(ctx, PlayOptions(path, rate=20.0), listener)
    try:
        stats = player.play()
    finally:
        player.destroy_node()
    assert stats.published == {"/imu/data_raw": 75}
    assert [d.offset for d in player.damage] == [chunks[1].chunk_start_offset]
    assert listener.wait_count("/imu/data_raw", 75)
    assert listener.values("/imu/data_raw") == [float(i) for i in range(100) if not 25 <= i < 50]
