"""Parameters of the ``bag_recorder`` node: declaration, validation, output, subscription QoS.

The node itself is :mod:`road_id.nodes.bag_recorder`; its docstring lists the parameters.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.topic_endpoint_info import TopicEndpointInfo

from road_id.errors import ConfigError
from road_id.io.bags.qos import qos_from_rmw

EXECUTORS = ("events", "single")
PARAMETERS = (  #: every parameter; all read-only
    "topics",
    "output",
    "max_duration_s",
    "max_size_mb",
    "compression",
    "qos_depth",
    "discovery_period_s",
    "chunk_interval_s",
    "executor",
    "autostart",
)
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
    output: Path | None  #: None: a new ``default_output()`` at each configure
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
    return RecorderConfig(
        tuple(names),
        Path(output) if output.strip() else None,
        float(max_duration_s),
        float(max_size_mb),
        compression,
        int(qos_depth),
        float(discovery_period_s),
        float(chunk_interval_s),
        executor,
    )


def bag_directory(config: RecorderConfig, now: datetime | None = None) -> Path:
    """Return the directory for the next bag; ConfigError if it exists (never overwritten)."""
    out = config.output if config.output is not None else default_output(now)
    if out.exists() or out.is_symlink():
        raise ConfigError(f"parameter 'output': {out} exists already; refusing to overwrite")
    return out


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


def declare_parameters(node: Node) -> None:
    """Declare the recorder's parameters on ``node``, each read-only with a description."""
    ro = {"read_only": True}
    declare = node.declare_parameter
    declare(
        "topics",
        list(DEFAULT_TOPICS),
        ParameterDescriptor(description="topics to record", **ro),
    )
    declare(
        "output",
        "",
        ParameterDescriptor(
            description="bag directory to create ('' = bags/road_id_<UTC time>)", **ro
        ),
    )
    declare(
        "max_duration_s",
        0.0,
        ParameterDescriptor(description="split after this many seconds (0 = never)", **ro),
    )
    declare(
        "max_size_mb",
        0.0,
        ParameterDescriptor(description="split at this many MB (10^6 bytes; 0 = never)", **ro),
    )
    declare(
        "compression",
        "none",
        ParameterDescriptor(description="'none' or 'zstd' chunk compression", **ro),
    )
    declare("qos_depth", 1000, ParameterDescriptor(description="subscription history depth", **ro))
    declare(
        "discovery_period_s",
        0.25,
        ParameterDescriptor(description="period of the search for topics not yet found (s)", **ro),
    )
    declare(
        "chunk_interval_s",
        1.0,
        ParameterDescriptor(description="write the open MCAP chunk out this often (s)", **ro),
    )
    declare(
        "executor",
        "events",
        ParameterDescriptor(
            description="'events' (experimental EventsExecutor) or 'single'", **ro
        ),
    )
    declare(
        "autostart",
        True,
        ParameterDescriptor(
            description="configure and activate at start; false: wait in unconfigured "
            "for 'ros2 lifecycle set'",
            **ro,
        ),
    )
