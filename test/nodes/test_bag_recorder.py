"""bag_recorder node.

Every published message in the bag, QoS handling, parameter checks, and a clean close on
SIGTERM / SIGINT of the real executable.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

rclpy = pytest.importorskip("rclpy")

from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data  # noqa: E402
from rosbags.rosbag2 import Reader  # noqa: E402
from sensor_msgs.msg import Imu  # noqa: E402

from road_id.errors import ConfigError  # noqa: E402
from road_id.io.bags import bag_info, deserialize, read_messages  # noqa: E402
from road_id.nodes.bag_recorder import BagRecorder  # noqa: E402

pytestmark = pytest.mark.ros
ROOT = Path(__file__).resolve().parents[2]
TOPIC = "/imu/data_raw"


def make_imu(i: int) -> Imu:
    msg = Imu()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(i * 1_000_000, 1_000_000_000)
    msg.header.frame_id = "imu_link"
    msg.linear_acceleration.z = 9.80665 + 1e-3 * i
    msg.angular_velocity.x = -1e-4 * i
    return msg


def wait_for(predicate: Callable[[], bool], timeout: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.01)
    return predicate()


@pytest.fixture
def ctx() -> Iterator[Context]:
    context = Context()
    rclpy.init(context=context)
    yield context
    rclpy.try_shutdown(context=context)


@pytest.fixture
def spin(ctx: Context) -> Iterator[Callable[..., None]]:
    """Yield ``spin(node, ...)``, which spins the nodes in a background SingleThreadedExecutor."""
    executor = SingleThreadedExecutor(context=ctx)
    stop = threading.Event()
    thread = threading.Thread(
        target=lambda: [executor.spin_once(timeout_sec=0.02) for _ in iter(stop.is_set, True)],
        daemon=True,
    )

    def add(*nodes: Node) -> None:
        for node in nodes:
            executor.add_node(node)
        if not thread.is_alive():
            thread.start()

    yield add
    stop.set()
    thread.join(timeout=5)
    for node in list(executor.get_nodes()):
        executor.remove_node(node)
        node.destroy_node()
    executor.shutdown()


def recorder(ctx: Context, output: Path, **params: object) -> BagRecorder:
    overrides = [
        Parameter("output", value=str(output)),
        Parameter("discovery_period_s", value=0.05),
    ]
    overrides += [Parameter(k, value=v) for k, v in params.items()]
    return BagRecorder(context=ctx, parameter_overrides=overrides)


def test_records_every_reliable_message_in_order(ctx: Context, spin, tmp_path: Path) -> None:
    n = 500
    source = Node("imu_source", context=ctx)
    pub = source.create_publisher(
        Imu, "imu/data_raw", QoSProfile(depth=n, reliability=ReliabilityPolicy.RELIABLE)
    )
    rec = recorder(ctx, tmp_path / "bag", topics=["imu/data_raw", "/not_published"])
    spin(source, rec)
    assert wait_for(lambda: rec.subscribed_topics == [TOPIC] and pub.get_subscription_count() == 1)
    assert rec.pending_topics == ["/not_published"]
    t_before = time.time_ns()
    for i in range(n):
        pub.publish(make_imu(i))
        if i % 50 == 49:
            time.sleep(0.005)
    assert wait_for(lambda: rec.writer.topic_counts[TOPIC] == n)
    t_after = time.time_ns()
    summary = rec.close()
    assert summary.topic_counts == {TOPIC: n}
    got = list(read_messages(tmp_path / "bag"))
    # every message, in order; compared decoded since CDR padding bytes are unspecified
    assert [deserialize(raw, t) for _, t, _, raw in got] == [make_imu(i) for i in range(n)]
    stamps = [stamp for _, _, stamp, _ in got]
    assert stamps == sorted(stamps)
    assert t_before <= stamps[0] and stamps[-1] <= t_after  # receive time (system clock)
    info = bag_info(tmp_path / "bag")
    topic = info.topic(TOPIC)
    assert topic.msgtype == "sensor_msgs/msg/Imu" and topic.message_count == n
    assert [q.reliability.name for q in topic.offered_qos_profiles] == ["RELIABLE"]
    with Reader(tmp_path / "bag") as reader:  # rosbags reads it as a rosbag2 bag
        assert reader.message_count == n


def test_sensor_data_publisher_is_recorded_best_effort(ctx: Context, spin, tmp_path: Path) -> None:
    source = Node("imu_source", context=ctx)
    pub = source.create_publisher(Imu, "imu/data_raw", qos_profile_sensor_data)
    rec = recorder(ctx, tmp_path / "bag", topics=["imu/data_raw"])
    spin(source, rec)
    # a reliable subscription would not match this publisher: the count proves the choice
    assert wait_for(lambda: pub.get_subscription_count() == 1)
    for i in range(50):
        pub.publish(make_imu(i))
        time.sleep(0.002)
    assert wait_for(lambda: rec.writer.topic_counts[TOPIC] >= 45)  # best effort may drop a few
    rec.close()
    topic = bag_info(tmp_path / "bag").topic(TOPIC)
    assert [q.reliability.name for q in topic.offered_qos_profiles] == ["BEST_EFFORT"]
    assert topic.type_description_hash.startswith("RIHS01_")


@pytest.mark.parametrize(
    "params, field",
    [
        ({"compression": "lz4"}, "compression"),
        ({"qos_depth": 0}, "qos_depth"),
        ({"max_duration_s": -1.0}, "max_duration_s"),
        ({"topics": ["imu/data_raw", "imu/data_raw"]}, "topics"),
        ({"executor": "multi"}, "executor"),
    ],
)
def test_bad_parameters_are_refused_with_the_name(
    ctx: Context, tmp_path: Path, params: dict, field: str
) -> None:
    with pytest.raises(ConfigError, match=field):
        recorder(ctx, tmp_path / "bag", **params)
    assert not (tmp_path / "bag").exists()


def test_existing_output_and_runtime_changes_are_refused(ctx: Context, tmp_path: Path) -> None:
    (tmp_path / "old").mkdir()
    with pytest.raises(ConfigError, match="output"):
        recorder(ctx, tmp_path / "old")
    rec = recorder(ctx, tmp_path / "bag")
    try:
        result = rec.set_parameters([Parameter("compression", value="zstd")])[0]
        assert not result.successful and result.reason
        assert rec.get_parameter("compression").value == "none"
    finally:
        rec.close()
        rec.destroy_node()
    assert bag_info(tmp_path / "bag").message_count == 0


@pytest.mark.slow
@pytest.mark.parametrize("sig, executor", [(signal.SIGTERM, "events"), (signal.SIGINT, "single")])
def test_signal_closes_the_bag_of_the_real_executable(
    ctx: Context, tmp_path: Path, sig: signal.Signals, executor: str
) -> None:
    n = 300
    out = tmp_path / "bag"
    source = Node("imu_source", context=ctx)
    pub = source.create_publisher(
        Imu, "imu/data_raw", QoSProfile(depth=n, reliability=ReliabilityPolicy.RELIABLE)
    )
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "road_id.nodes.bag_recorder",
            "--ros-args",
            "-p",
            "topics:=[imu/data_raw]",
            "-p",
            f"output:={out}",
            "-p",
            "discovery_period_s:=0.05",
            "-p",
            "max_duration_s:=0.2",
            "-p",
            f"executor:={executor}",
        ],
        cwd=ROOT,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        assert wait_for(lambda: pub.get_subscription_count() == 1, timeout=30), "no recorder"
        for i in range(n):
            pub.publish(make_imu(i))
            time.sleep(0.001)
        assert pub.wait_for_all_acked(rclpy.duration.Duration(seconds=10))
        time.sleep(0.3)  # let the recorder's executor take the acknowledged samples
        proc.send_signal(sig)
        output, _ = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
        source.destroy_node()
    assert proc.returncode == 0, output
    assert f"{TOPIC}: {n}" in output  # the per-topic count is logged
    info = bag_info(out)
    assert info.message_count == n and len(info.files) >= 2  # split by duration
    assert [deserialize(raw, t) for _, t, _, raw in read_messages(out)] == [
        make_imu(i) for i in range(n)
    ]
    assert not [p for p in out.iterdir() if p.name not in info.files + ("metadata.yaml",)]


def test_an_idle_recorder_writes_its_open_chunk_within_a_second(
    ctx: Context, spin, tmp_path: Path
) -> None:
    from road_id.io.bags.chunks import McapFile, iter_messages

    n = 20
    out = tmp_path / "bag"
    source = Node("imu_source", context=ctx)
    pub = source.create_publisher(
        Imu, "imu/data_raw", QoSProfile(depth=n, reliability=ReliabilityPolicy.RELIABLE)
    )
    rec = recorder(ctx, out, topics=["imu/data_raw"])
    spin(source, rec)
    assert wait_for(lambda: pub.get_subscription_count() == 1)
    for i in range(n):
        pub.publish(make_imu(i))
    assert wait_for(lambda: rec.writer.topic_counts[TOPIC] == n)
    t_last = time.monotonic()

    def on_disk() -> int:  # what a crash now would leave: complete chunks only
        with McapFile(out / "bag_0.mcap") as mfile:
            return sum(1 for _ in iter_messages(mfile, lambda d: None))

    assert on_disk() < n  # the messages sit in the open chunk at first
    assert wait_for(lambda: on_disk() == n, timeout=3.0)
    assert time.monotonic() - t_last < 1.5  # chunk_interval_s 1 s, checked every 0.25 s
    rec.close()
    assert bag_info(out).message_count == n


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run(
        [sys.executable, "-m", "road_id.cli", *args],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )


def _start_recorder(out: Path, *params: str) -> subprocess.Popen[str]:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    args = [
        sys.executable,
        "-m",
        "road_id.nodes.bag_recorder",
        "--ros-args",
        "-p",
        "topics:=[imu/data_raw]",
        "-p",
        f"output:={out}",
        "-p",
        "discovery_period_s:=0.05",
    ]
    for p in params:
        args += ["-p", p]
    return subprocess.Popen(
        args, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )


@pytest.mark.slow
def test_a_killed_recorder_is_reported_by_every_reader_and_recovered(
    ctx: Context, tmp_path: Path
) -> None:
    n = 300
    out = tmp_path / "bag"
    source = Node("imu_source", context=ctx)
    pub = source.create_publisher(
        Imu, "imu/data_raw", QoSProfile(depth=n, reliability=ReliabilityPolicy.RELIABLE)
    )
    proc = _start_recorder(out)
    try:
        assert wait_for(lambda: pub.get_subscription_count() == 1, timeout=30), "no recorder"
        for i in range(n):
            pub.publish(make_imu(i))
        assert pub.wait_for_all_acked(rclpy.duration.Duration(seconds=10))
        time.sleep(1.6)  # idle: the flush timer writes the open chunk out
        proc.kill()
        proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
        source.destroy_node()
    assert proc.returncode == -signal.SIGKILL
    for args in (
        ("bag", "info", str(out)),
        ("play", str(out)),
        ("identify", str(out), "--out", str(tmp_path / "x.csv")),
    ):
        result = _cli(*args)
        assert result.returncode == 2, (args, result.stdout, result.stderr)
        assert "Traceback" not in result.stderr
        assert (
            "was not closed" in result.stderr
            and f"{n} messages are recoverable" in result.stderr
            and f"road-id bag recover {out}" in result.stderr
        ), result.stderr
    result = _cli("bag", "recover", str(out))
    assert result.returncode == 0 and f"total: {n} messages" in result.stdout, result.stdout
    assert [deserialize(raw, t) for _, t, _, raw in read_messages(out)] == [
        make_imu(i) for i in range(n)
    ]


@pytest.fixture
def small_disk(tmp_path: Path) -> Iterator[Path]:
    """Mount a 2 MB tmpfs (needs root); skip where it cannot be mounted."""
    disk = tmp_path / "disk"
    disk.mkdir()
    mounted = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=2m", "tmpfs", str(disk)],
        capture_output=True,
        text=True,
    )
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {mounted.stderr.strip()}")
    try:
        yield disk
    finally:
        subprocess.run(["umount", "-l", str(disk)], check=False)


@pytest.mark.slow
def test_a_full_disk_ends_the_recording_with_every_earlier_file_intact(
    ctx: Context, small_disk: Path
) -> None:
    from road_id.io.bags.chunks import McapFile
    from road_id.io.bags.layout import open_layout

    out = small_disk / "bag"
    source = Node("imu_source", context=ctx)
    pub = source.create_publisher(
        Imu, "imu/data_raw", QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    )
    proc = _start_recorder(out, "max_size_mb:=0.4")
    try:
        assert wait_for(lambda: pub.get_subscription_count() == 1, timeout=30), "no recorder"
        i = 0
        deadline = time.monotonic() + 60
        while proc.poll() is None and time.monotonic() < deadline:
            pub.publish(make_imu(i))  # about 6000 messages fill the disk
            i += 1
            if i % 100 == 0:
                time.sleep(0.01)
        output, _ = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
        source.destroy_node()
    assert proc.returncode == 1, output
    assert "No space left on device" in output and "Traceback" not in output, output
    assert "recording stopped" in output and "road-id bag recover" in output
    layout = open_layout(out, check_closed=False)
    assert len(layout.files) >= 3  # 0.4 MB files on a 2 MB disk
    for file in layout.files:  # every listed file is complete and every chunk good
        with McapFile(file) as mfile:
            assert mfile.status == "closed"
            assert mfile.summary.statistics.message_count > 500
            assert all(block.damage is None for block in mfile.blocks())
    assert (
        f"Complete files listed in metadata.yaml: {', '.join(f.name for f in layout.files)}"
        in output
    )
