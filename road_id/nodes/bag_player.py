"""``bag_player`` node (and ``road-id play``): publish a recorded bag with its timing.

Each message is published as the serialized bytes it was recorded as (rclpy's
``Publisher.publish`` accepts ``bytes``), at ``start + (t_msg - t_first) / rate`` on the
monotonic clock: one deadline loop that sleeps until the next message is due (no timer
per message, so timing does not drift). ``t_msg`` is the bag's log time (the
recorder's receive time).

``/clock`` (rosgraph_msgs/Clock, reliable depth 1: any subscriber matches) carries
the bag time being played: at ``clock_rate_hz``, or with every message when it is 0.
Nodes that should follow the bag run with ``use_sim_time:=true``.

Publisher QoS per topic comes from the bag's ``offered_qos_profiles``: best effort when
every recorded publisher was best effort, else reliable; transient local when all were;
history keep-last ``qos_depth``. A topic without stored QoS gets reliable, depth 100.

Parameters: ``bag`` (string, required), ``rate`` (> 0), ``loop`` (bool), ``topics``
(string[], empty = all), ``clock`` (bool), ``clock_rate_hz`` (>= 0), ``start_offset_s``
(>= 0: skip that much of the bag's start), ``delay_s`` (>= 0: wait before the first
message, for subscribers to connect), ``qos_depth`` (>= 1).
"""

from __future__ import annotations

import signal
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import rclpy
from builtin_interfaces.msg import Time as TimeMsg
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.context import Context
from rclpy.exceptions import ParameterUninitializedException
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rosbags.interfaces import Qos, QosDurability, QosReliability
from rosgraph_msgs.msg import Clock

from road_id.errors import ConfigError, UserError
from road_id.io.bags import BagInfo, ChunkDamage, bag_info, read_messages, resolve_msg_class

NODE_NAME = "bag_player"
#: Reliable, so that best-effort (rclpy's TimeSource, rclcpp's ClockQoS) and reliable
#: subscribers both match; depth 1, since only the latest time matters.
CLOCK_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)


@dataclass(frozen=True)
class PlayOptions:
    """What to play and how; :meth:`validate` names a bad field."""

    bag: Path
    rate: float = 1.0
    loop: bool = False
    topics: tuple[str, ...] = ()
    clock: bool = False
    clock_rate_hz: float = 100.0
    start_offset_s: float = 0.0
    delay_s: float = 0.0
    qos_depth: int = 100
    #: before playing, wait (up to 30 s) for this many subscribers per topic
    wait_for_subscribers: int = 0

    def validate(self) -> PlayOptions:
        """Return the options unchanged; raise ConfigError naming the first bad parameter."""
        if not (self.rate > 0 and self.rate < float("inf")):
            raise ConfigError(f"parameter 'rate' must be a finite number > 0, got {self.rate}")
        if not self.clock_rate_hz >= 0:
            raise ConfigError(
                f"parameter 'clock_rate_hz' must be >= 0 (0 = with each "
                f"message), got {self.clock_rate_hz}"
            )
        if not self.start_offset_s >= 0:
            raise ConfigError(
                f"parameter 'start_offset_s' must be >= 0, got {self.start_offset_s}"
            )
        if not self.delay_s >= 0:
            raise ConfigError(f"parameter 'delay_s' must be >= 0, got {self.delay_s}")
        if self.qos_depth < 1:
            raise ConfigError(f"parameter 'qos_depth' must be >= 1, got {self.qos_depth}")
        if self.wait_for_subscribers < 0:
            raise ConfigError(
                f"parameter 'wait_for_subscribers' must be >= 0, got {self.wait_for_subscribers}"
            )
        return self


@dataclass
class PlayStats:
    """What one :meth:`BagPlayer.play` call published."""

    published: dict[str, int] = field(default_factory=dict)
    clock_messages: int = 0
    loops: int = 0  #: complete passes over the bag
    wall_s: float = 0.0  #: time from the first to the last message published (s)
    stopped: bool = False  #: ended by the stop event or a shutdown

    @property
    def message_count(self) -> int:
        """Messages published, all topics (``/clock`` not counted)."""
        return sum(self.published.values())


def publisher_qos(offered: Sequence[Qos], depth: int = 100) -> QoSProfile:
    """Build the publisher QoS replaying what the recorded publishers offered.

    See the module docstring.
    """
    if not offered:
        return QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=depth,
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.VOLATILE,
        )
    best_effort = all(q.reliability == QosReliability.BEST_EFFORT for q in offered)
    latched = all(q.durability == QosDurability.TRANSIENT_LOCAL for q in offered)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.BEST_EFFORT if best_effort else ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


def _time_msg(ns: int) -> TimeMsg:
    sec, nanosec = divmod(int(ns), 1_000_000_000)
    return TimeMsg(sec=sec, nanosec=nanosec)


class BagPlayer(Node):
    """Publishers for a bag's topics; :meth:`play` runs the playback in the calling thread."""

    def __init__(self, options: PlayOptions | None = None, **node_kwargs: Any) -> None:
        super().__init__(NODE_NAME, **node_kwargs)
        d = options or PlayOptions(Path(""))
        ro = {"read_only": True}
        self.declare_parameter(
            "bag",
            str(d.bag) if options else "",
            ParameterDescriptor(description="bag directory", **ro),
        )
        self.declare_parameter(
            "rate", float(d.rate), ParameterDescriptor(description="playback speed factor", **ro)
        )
        self.declare_parameter("loop", bool(d.loop), ParameterDescriptor(**ro))
        # An empty default would be typed as a byte array: declare the type, no value.
        self.declare_parameter(
            "topics",
            list(d.topics) or Parameter.Type.STRING_ARRAY,
            ParameterDescriptor(description="topics to play (unset = all)", **ro),
        )
        self.declare_parameter(
            "clock",
            bool(d.clock),
            ParameterDescriptor(description="publish /clock with the bag time", **ro),
        )
        self.declare_parameter(
            "clock_rate_hz",
            float(d.clock_rate_hz),
            ParameterDescriptor(description="/clock rate (Hz); 0 = with each message", **ro),
        )
        self.declare_parameter(
            "start_offset_s",
            float(d.start_offset_s),
            ParameterDescriptor(description="skip this much of the bag's start (s)", **ro),
        )
        self.declare_parameter(
            "delay_s",
            float(d.delay_s),
            ParameterDescriptor(description="wait this long before playing (s)", **ro),
        )
        self.declare_parameter("qos_depth", int(d.qos_depth), ParameterDescriptor(**ro))
        self.declare_parameter(
            "wait_for_subscribers",
            int(d.wait_for_subscribers),
            ParameterDescriptor(
                description="wait (up to 30 s) until every played topic has this many subscribers",
                **ro,
            ),
        )
        get = self.get_parameter
        try:
            topics = tuple(t for t in (get("topics").value or []) if t.strip())
        except ParameterUninitializedException:
            topics = ()
        bag = str(get("bag").value).strip()
        if not bag:
            raise ConfigError(
                "parameter 'bag': the bag directory to play is required (-p bag:=DIR)"
            )
        self.options = PlayOptions(
            Path(bag),
            float(get("rate").value),
            bool(get("loop").value),
            tuple(t if t.startswith("/") else self.resolve_topic_name(t) for t in topics),
            bool(get("clock").value),
            float(get("clock_rate_hz").value),
            float(get("start_offset_s").value),
            float(get("delay_s").value),
            int(get("qos_depth").value),
            int(get("wait_for_subscribers").value),
        ).validate()
        self.info: BagInfo = bag_info(self.options.bag)
        names = self.options.topics or tuple(t.name for t in self.info.topics)
        self._topic_pubs: dict[str, Any] = {}
        for name in names:
            topic = self.info.topic(name)
            self._topic_pubs[name] = self.create_publisher(
                resolve_msg_class(topic.msgtype),
                name,
                publisher_qos(topic.offered_qos_profiles, self.options.qos_depth),
            )
        self._clock_pub = (
            self.create_publisher(Clock, "/clock", CLOCK_QOS) if self.options.clock else None
        )
        self.damage: list[ChunkDamage] = []  #: damaged chunks skipped (each reported once)
        self.get_logger().info(
            f"bag {self.options.bag}: {len(names)} topic(s), "
            f"{self.info.duration_s:.3f} s, rate {self.options.rate}"
        )

    @property
    def topics(self) -> list[str]:
        """Topics this player publishes."""
        return sorted(self._topic_pubs)

    def publisher_for(self, topic: str) -> Any:
        """Return the publisher of ``topic``, or of ``/clock``."""
        if topic == "/clock" and self._clock_pub is not None:
            return self._clock_pub
        return self._topic_pubs[topic]

    # ------------------------------------------------------------------ playback
    def play(self, stop: threading.Event | None = None, max_loops: int | None = None) -> PlayStats:
        """Play the bag (again and again with ``loop``).

        Until done, ``stop`` is set, or the context shuts down. ``max_loops`` bounds the passes
        when looping.
        """
        stop = stop or threading.Event()
        stats = PlayStats({name: 0 for name in self._topic_pubs})
        if self.options.delay_s and stop.wait(self.options.delay_s):
            stats.stopped = True
            return stats
        deadline = time.monotonic() + 30.0
        while (
            any(
                pub.get_subscription_count() < self.options.wait_for_subscribers
                for pub in self._topic_pubs.values()
            )
            and time.monotonic() < deadline
        ):
            if stop.wait(0.05):
                stats.stopped = True
                return stats
        t_first_wall: int | None = None
        t_last_wall = 0
        while True:
            done, first, last = self._play_once(stop, stats)
            if first is not None:
                t_first_wall = first if t_first_wall is None else t_first_wall
                t_last_wall = last
            if not done:
                stats.stopped = True
                break
            stats.loops += 1
            if not self.options.loop or (max_loops is not None and stats.loops >= max_loops):
                break
            if first is None:  # nothing to play at all: do not spin
                break
        if t_first_wall is not None:
            stats.wall_s = (t_last_wall - t_first_wall) / 1e9
        return stats

    def _running(self, stop: threading.Event) -> bool:
        return not stop.is_set() and self.context.ok()

    def _play_once(self, stop: threading.Event, stats: PlayStats) -> tuple[bool, int | None, int]:
        """One pass; returns (completed, wall ns of first publish, wall ns of last)."""
        opts = self.options
        start_ns = self.info.start_ns + int(round(opts.start_offset_s * 1e9))
        rate = opts.rate
        tick_ns = int(1e9 / opts.clock_rate_hz) if self._clock_pub and opts.clock_rate_hz else 0
        wall0: int | None = None
        bag0 = start_ns
        next_tick = 0
        last_wall = 0
        messages = read_messages(
            opts.bag, list(self._topic_pubs) or None, on_damage=self._on_damage
        )
        try:
            for topic, _msgtype, stamp, raw in messages:
                if stamp < start_ns:
                    continue
                if wall0 is None:
                    wall0 = time.monotonic_ns()
                    bag0 = stamp
                    next_tick = wall0
                due = wall0 + int((stamp - bag0) / rate)
                while True:  # sleep until due, emitting /clock ticks on the way
                    if not self._running(stop):
                        return False, wall0, last_wall
                    now = time.monotonic_ns()
                    if tick_ns and next_tick <= now:
                        # bag time now, but never past a message not yet published
                        self._publish_clock(min(bag0 + int((now - wall0) * rate), stamp), stats)
                        next_tick += tick_ns
                        if next_tick <= now:  # fell behind: no burst of stale ticks
                            next_tick = now + tick_ns
                        continue
                    if now >= due:
                        break
                    wake = min(due, next_tick) if tick_ns else due
                    stop.wait(min((wake - now) / 1e9, 0.1))
                if self._clock_pub is not None and not tick_ns:
                    self._publish_clock(stamp, stats)
                self._topic_pubs[topic].publish(raw if isinstance(raw, bytes) else bytes(raw))
                stats.published[topic] += 1
                last_wall = time.monotonic_ns()
        finally:
            messages.close()
        return True, wall0, last_wall

    def _on_damage(self, damage: ChunkDamage) -> None:
        if damage not in self.damage:
            self.damage.append(damage)
            self.get_logger().warning(f"bag {self.options.bag}: {damage.describe()}")

    def _publish_clock(self, bag_ns: int, stats: PlayStats) -> None:
        assert self._clock_pub is not None
        self._clock_pub.publish(Clock(clock=_time_msg(bag_ns)))
        stats.clock_messages += 1


def _overrides(options: PlayOptions) -> list[Parameter]:
    return [
        Parameter("bag", value=str(options.bag)),
        Parameter("rate", value=float(options.rate)),
        Parameter("loop", value=bool(options.loop)),
        *([Parameter("topics", value=list(options.topics))] if options.topics else []),
        Parameter("clock", value=bool(options.clock)),
        Parameter("clock_rate_hz", value=float(options.clock_rate_hz)),
        Parameter("start_offset_s", value=float(options.start_offset_s)),
        Parameter("delay_s", value=float(options.delay_s)),
        Parameter("qos_depth", value=int(options.qos_depth)),
        Parameter("wait_for_subscribers", value=int(options.wait_for_subscribers)),
    ]


def run_player(options: PlayOptions | None = None, args: Sequence[str] | None = None) -> PlayStats:
    """Run a player until the bag ends (or forever with ``loop``); SIGINT/SIGTERM stop it.

    ``options`` (used by ``road-id play``) override ROS parameters given in ``args``.
    Parameter services are served from a background executor thread. Must run in the
    main thread (signal handlers).
    """
    context = Context()
    rclpy.init(
        args=list(args) if args is not None else None,
        context=context,
        signal_handler_options=SignalHandlerOptions.NO,
    )
    stop = threading.Event()
    previous = {
        s: signal.signal(s, lambda *_: stop.set()) for s in (signal.SIGINT, signal.SIGTERM)
    }
    node: BagPlayer | None = None
    executor = SingleThreadedExecutor(context=context)
    spinner: threading.Thread | None = None
    try:
        kwargs: dict[str, Any] = {"context": context}
        if options is not None:
            kwargs["parameter_overrides"] = _overrides(options.validate())
        node = BagPlayer(**kwargs)
        executor.add_node(node)
        spinner = threading.Thread(target=_spin, args=(executor, stop), daemon=True)
        spinner.start()
        stats = node.play(stop)
        log = node.get_logger()
        log.info(
            f"published {stats.message_count} messages in {stats.wall_s:.3f} s "
            f"({stats.loops} pass(es)){' - stopped' if stats.stopped else ''}"
        )
        return stats
    finally:
        stop.set()
        if spinner is not None:
            spinner.join(timeout=2.0)
        executor.shutdown(timeout_sec=1.0)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown(context=context)
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _spin(executor: SingleThreadedExecutor, stop: threading.Event) -> None:
    while not stop.is_set() and executor.context.ok():
        try:
            executor.spin_once(timeout_sec=0.1)
        except Exception:  # noqa: BLE001 - shutdown races end the service thread quietly
            break


def main(args: Sequence[str] | None = None) -> int:
    """``ros2 run road_id bag_player --ros-args -p bag:=DIR [-p rate:=2.0 ...]``."""
    try:
        run_player(args=args)
    except UserError as exc:
        print(f"{NODE_NAME}: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
