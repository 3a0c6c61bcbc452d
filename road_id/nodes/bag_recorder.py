"""``bag_recorder`` node: record topics of any type into a rosbag2 MCAP bag.

Thin by design: each subscription hands its serialized message (``raw=True``, no
decoding) to :class:`road_id.io.bags.BagWriter` with the receive time of this node's clock
(``now()``, as rosbag2's recorder does; with ``use_sim_time`` that is ``/clock`` time).
The message's own ``header.stamp`` stays inside the message.

A topic is subscribed once it has a publisher: its type is taken from the graph
(polled every ``discovery_period_s``) and its publishers' QoS is stored as the bag's
``offered_qos_profiles``. The subscription QoS is compatible with every publisher:
reliable only when all publishers are reliable, otherwise best effort; transient local
only when all are. History keep-last of ``qos_depth``.

Parameters (read-only once recording):

===================== ============== ==========================================================
``topics``            string[]       topics to record (relative names resolve in the node's
                                     namespace); default the pipeline's eight topics
``output``            string         bag directory to create; '' = ``bags/road_id_<UTC time>``
``max_duration_s``    double         start a new file after this long (s); 0 = never
``max_size_mb``       double         start a new file at this size (MB = 10^6 bytes); 0 = never
``compression``       string         ``none`` or ``zstd`` (MCAP chunk compression)
``qos_depth``         int            subscription history depth (>= 1)
``discovery_period_s``double         how often to look for topics not yet found (s)
``chunk_interval_s``  double         write the open chunk out this often (s), also when idle
                                     (a timer); bounds what a crash loses. 0 = by size only
``executor``          string         ``events`` (rclpy's experimental EventsExecutor, about 4x
                                     less CPU per message) or ``single`` (SingleThreadedExecutor)
===================== ============== ==========================================================

SIGINT and SIGTERM close the bag cleanly (summary, footer, metadata.yaml) and the node
logs the message count per topic. A file-system error (a full disk) ends the recording:
the node logs what is complete and what ``road-id bag recover`` can restore, and exits 1.
"""

from __future__ import annotations

import signal
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import datetime, timezone
from functools import partial
from pathlib import Path
from typing import Any

import rclpy
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.topic_endpoint_info import TopicEndpointInfo

from road_id.errors import ConfigError, UserError
from road_id.io.bags import BagWriteError, BagWriter, WriteSummary, resolve_msg_class
from road_id.io.bags.qos import qos_from_rmw

NODE_NAME = "bag_recorder"
DRAIN_S = 0.2  #: after a stop signal, keep taking queued messages this long (s)
FLUSH_CHECKS = 4  #: flush-timer ticks per chunk_interval_s (loss <= 1.25 intervals)
_PARAMETERS = (
    "topics",
    "output",
    "max_duration_s",
    "max_size_mb",
    "compression",
    "qos_depth",
    "discovery_period_s",
    "chunk_interval_s",
    "executor",
)
EXECUTORS = ("events", "single")
DEFAULT_TOPICS = [
    "imu/data_raw",
    "body/accel",
    "odom",
    "road/truth",
    "fix",
    "road/profile",
    "road/roughness",
    "/diagnostics",
]


@dataclass(frozen=True)
class RecorderConfig:
    """Validated recorder parameters."""

    topics: tuple[str, ...]
    output: Path
    max_duration_s: float
    max_size_mb: float
    compression: str
    qos_depth: int
    discovery_period_s: float
    chunk_interval_s: float
    executor: str = "events"


def default_output(now: datetime | None = None) -> Path:
    """``bags/road_id_<UTC YYYY_MM_DD-HH_MM_SS>`` (rosbag2's naming style)."""
    now = now or datetime.now(timezone.utc)
    return Path("bags") / f"road_id_{now.strftime('%Y_%m_%d-%H_%M_%S')}"


def validate_config(
    topics: Sequence[str],
    output: str,
    max_duration_s: float,
    max_size_mb: float,
    compression: str,
    qos_depth: int,
    discovery_period_s: float = 0.25,
    chunk_interval_s: float = 1.0,
    executor: str = "events",
) -> RecorderConfig:
    """Check every parameter; ConfigError names the parameter and the reason."""
    names = [t.strip() for t in topics]
    if not names or any(not t for t in names):
        raise ConfigError("parameter 'topics': need at least one non-empty topic name")
    if len(set(names)) != len(names):
        raise ConfigError(f"parameter 'topics': duplicate names in {names}")
    if not max_duration_s >= 0:
        raise ConfigError(
            f"parameter 'max_duration_s' must be >= 0 (0 = no split), got {max_duration_s}"
        )
    if not max_size_mb >= 0:
        raise ConfigError(
            f"parameter 'max_size_mb' must be >= 0 (0 = no split), got {max_size_mb}"
        )
    if compression not in ("none", "zstd"):
        raise ConfigError(f"parameter 'compression' must be 'none' or 'zstd', got {compression!r}")
    if qos_depth < 1:
        raise ConfigError(f"parameter 'qos_depth' must be >= 1, got {qos_depth}")
    if not discovery_period_s > 0:
        raise ConfigError(f"parameter 'discovery_period_s' must be > 0, got {discovery_period_s}")
    if not chunk_interval_s >= 0:
        raise ConfigError(f"parameter 'chunk_interval_s' must be >= 0, got {chunk_interval_s}")
    if executor not in EXECUTORS:
        raise ConfigError(
            f"parameter 'executor' must be one of {', '.join(EXECUTORS)}, got {executor!r}"
        )
    out = Path(output) if output.strip() else default_output()
    if out.exists():
        raise ConfigError(f"parameter 'output': {out} exists already; refusing to overwrite")
    return RecorderConfig(
        tuple(names),
        out,
        float(max_duration_s),
        float(max_size_mb),
        compression,
        int(qos_depth),
        float(discovery_period_s),
        float(chunk_interval_s),
        executor,
    )


def subscription_qos(publishers: Sequence[TopicEndpointInfo], depth: int) -> QoSProfile:
    """Build a QoS that matches every publisher (see the module docstring)."""
    profiles = [p.qos_profile for p in publishers]
    reliable = bool(profiles) and all(
        q.reliability == ReliabilityPolicy.RELIABLE for q in profiles
    )
    latched = bool(profiles) and all(
        q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in profiles
    )
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


def offered_qos(publishers: Sequence[TopicEndpointInfo]) -> list[Any]:
    """Return the publishers' QoS as rosbags Qos tuples, for ``offered_qos_profiles``."""
    out = []
    for info in publishers:
        q = info.qos_profile
        out.append(
            qos_from_rmw(
                history=int(q.history),
                depth=int(q.depth),
                reliability=int(q.reliability),
                durability=int(q.durability),
                deadline_ns=q.deadline.nanoseconds,
                lifespan_ns=q.lifespan.nanoseconds,
                liveliness=int(q.liveliness),
                liveliness_lease_duration_ns=q.liveliness_lease_duration.nanoseconds,
                avoid_ros_namespace_conventions=bool(q.avoid_ros_namespace_conventions),
            )
        )
    return out


class BagRecorder(Node):
    """Records the configured topics; call :meth:`close` (or let :func:`main` do it)."""

    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__(NODE_NAME, **node_kwargs)
        ro = {"read_only": True}
        self.declare_parameter(
            "topics",
            list(DEFAULT_TOPICS),
            ParameterDescriptor(description="topics to record", **ro),
        )
        self.declare_parameter(
            "output",
            "",
            ParameterDescriptor(
                description="bag directory to create ('' = bags/road_id_<UTC time>)", **ro
            ),
        )
        self.declare_parameter(
            "max_duration_s",
            0.0,
            ParameterDescriptor(description="split after this many seconds (0 = never)", **ro),
        )
        self.declare_parameter(
            "max_size_mb",
            0.0,
            ParameterDescriptor(description="split at this many MB (10^6 bytes; 0 = never)", **ro),
        )
        self.declare_parameter(
            "compression",
            "none",
            ParameterDescriptor(description="'none' or 'zstd' chunk compression", **ro),
        )
        self.declare_parameter(
            "qos_depth", 1000, ParameterDescriptor(description="subscription history depth", **ro)
        )
        self.declare_parameter(
            "discovery_period_s",
            0.25,
            ParameterDescriptor(
                description="period of the search for topics not yet found (s)", **ro
            ),
        )
        self.declare_parameter(
            "chunk_interval_s",
            1.0,
            ParameterDescriptor(description="write the open MCAP chunk out this often (s)", **ro),
        )
        self.declare_parameter(
            "executor",
            "events",
            ParameterDescriptor(
                description="'events' (experimental EventsExecutor) or 'single'", **ro
            ),
        )
        self.add_on_set_parameters_callback(self._on_set_parameters)
        get = self.get_parameter
        self.config = validate_config(
            list(get("topics").value or []),
            str(get("output").value),
            float(get("max_duration_s").value),
            float(get("max_size_mb").value),
            str(get("compression").value),
            int(get("qos_depth").value),
            float(get("discovery_period_s").value),
            float(get("chunk_interval_s").value),
            str(get("executor").value),
        )
        self.writer = BagWriter(
            self.config.output,
            max_duration_s=self.config.max_duration_s,
            max_size_bytes=int(self.config.max_size_mb * 1e6),
            compression=self.config.compression,
            chunk_interval_s=self.config.chunk_interval_s,
            custom_data={"recorder": f"road_id {NODE_NAME}"},
        )
        self.writer.open()
        self._pending = {self.resolve_topic_name(t) for t in self.config.topics}
        self._recording_subs: dict[str, Any] = {}
        self._closed = False
        self.failure: BagWriteError | None = None  #: set when the file system failed
        self._lock = threading.Lock()
        self.get_logger().info(f"recording {sorted(self._pending)} into {self.config.output}")
        self._timer = self.create_timer(self.config.discovery_period_s, self._discover)
        # An idle recorder must also write its open chunk out, or a crash loses it.
        self._flush_timer = (
            self.create_timer(max(self.config.chunk_interval_s / FLUSH_CHECKS, 0.01), self._flush)
            if self.config.chunk_interval_s
            else None
        )
        self._discover()

    # ------------------------------------------------------------------ discovery
    def _discover(self) -> None:
        with self._lock:
            if self._closed or not self._pending:
                return
            graph = dict(self.get_topic_names_and_types())
            for topic in sorted(self._pending):
                types = graph.get(topic)
                publishers = self.get_publishers_info_by_topic(topic) if types else []
                if not publishers:
                    continue  # not published yet: the type and offered QoS are unknown
                msgtype = types[0]
                if len(types) > 1:
                    self.get_logger().warning(
                        f"{topic} has several types {types}; recording {msgtype}"
                    )
                self._pending.discard(topic)
                try:
                    cls = resolve_msg_class(msgtype)
                    hashes = {
                        str(p.topic_type_hash)
                        for p in publishers
                        if p.topic_type == msgtype and p.topic_type_hash.version > 0
                    }
                    self.writer.add_topic(
                        topic,
                        msgtype,
                        offered_qos(publishers),
                        hashes.pop() if len(hashes) == 1 else None,
                    )
                except BagWriteError as exc:
                    self._fail(exc)
                    return
                except UserError as exc:
                    self.get_logger().error(f"cannot record {topic}: {exc}")
                    continue
                qos = subscription_qos(publishers, self.config.qos_depth)
                self._recording_subs[topic] = self.create_subscription(
                    cls, topic, partial(self._on_message, topic), qos, raw=True
                )
                self.get_logger().info(
                    f"subscribed to {topic} [{msgtype}], {qos.reliability.name.lower()}"
                )
            if not self._pending:
                self._timer.cancel()

    def _on_message(self, topic: str, data: bytes) -> None:
        stamp = self.get_clock().now().nanoseconds
        with self._lock:
            if self._closed or self.failure is not None:
                return
            try:
                self.writer.write(topic, stamp, data)
            except BagWriteError as exc:
                self._fail(exc)

    def _flush(self) -> None:
        with self._lock:
            if self._closed or self.failure is not None:
                return
            try:
                self.writer.flush_if_due()
            except BagWriteError as exc:
                self._fail(exc)

    def _fail(self, exc: BagWriteError) -> None:
        """Stop recording after a file-system error (called with the lock held)."""
        if self.failure is None:
            self.failure = exc
            self.get_logger().error(str(exc))

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        fixed = [p.name for p in params if p.name in _PARAMETERS]
        if not fixed:
            return SetParametersResult(successful=True)
        names = ", ".join(fixed)
        return SetParametersResult(
            successful=False,
            reason=f"bag_recorder parameters are fixed while recording "
            f"({names}); restart the node to change them",
        )

    # ------------------------------------------------------------------ state
    @property
    def subscribed_topics(self) -> list[str]:
        """Topics being recorded (found on the graph)."""
        return sorted(self._recording_subs)

    @property
    def pending_topics(self) -> list[str]:
        """Configured topics not yet seen with a publisher."""
        return sorted(self._pending)

    def close(self) -> WriteSummary:
        """Stop recording, close the bag and log the count per topic. Idempotent."""
        with self._lock:
            first = not self._closed
            self._closed = True
        if first:
            for sub in self._recording_subs.values():
                self.destroy_subscription(sub)
            self._timer.cancel()
            if self._flush_timer is not None:
                self._flush_timer.cancel()
        try:
            summary = self.writer.close()
        except BagWriteError as exc:
            with self._lock:
                self._fail(exc)
            summary = self.writer.close()  # after the failure: what was completed
        if first:
            log = self.get_logger()
            if self.failure is not None:
                log.error(
                    f"recording ended by a write failure; {summary.message_count} "
                    f"messages in {len(summary.files)} complete file(s)"
                )
            else:
                log.info(
                    f"closed bag {summary.path}: {summary.message_count} messages in "
                    f"{len(summary.files)} file(s)"
                )
            for topic, n in sorted(summary.topic_counts.items()):
                log.info(f"  {topic}: {n}")
            for topic in sorted(self._pending):
                log.warning(f"  {topic}: never published, not recorded")
        return summary


def main(args: Sequence[str] | None = None) -> int:
    """``ros2 run road_id bag_recorder [--ros-args -p output:=DIR ...]``."""
    # rclpy's own handlers would shut the context down at once; ours just end the spin
    # loop, so the finally block below closes the bag on SIGINT and SIGTERM alike.
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()

    def on_signal(signum: int, _frame: Any) -> None:
        stop.set()

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    node: BagRecorder | None = None
    try:
        node = BagRecorder()
        executor = (
            EventsExecutor() if node.config.executor == "events" else SingleThreadedExecutor()
        )
        executor.add_node(node)
        while not stop.is_set() and rclpy.ok() and node.failure is None:
            executor.spin_once(timeout_sec=0.1)
        # Take what arrived before the signal but is still queued in the middleware.
        deadline = time.monotonic() + DRAIN_S
        while rclpy.ok() and time.monotonic() < deadline and node.failure is None:
            executor.spin_once(timeout_sec=0.01)
        node.close()
        return 1 if node.failure is not None else 0
    except UserError as exc:
        print(f"{NODE_NAME}: error: {exc}", file=sys.stderr)
        return 2
    except ExternalShutdownException:
        return 0
    finally:
        if node is not None:
            node.close()
            node.destroy_node()
        rclpy.try_shutdown()
        for sig, handler in previous.items():
            signal.signal(sig, handler)


if __name__ == "__main__":
    raise SystemExit(main())
