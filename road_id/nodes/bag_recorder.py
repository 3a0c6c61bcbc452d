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

Parameters (all read-only):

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
``autostart``         bool           configure and activate at start (default true); false:
                                     wait in ``unconfigured`` for ``ros2 lifecycle set``
===================== ============== ==========================================================

A managed (lifecycle) node: ``configure`` opens a new bag (directory, first file,
metadata.yaml), ``activate`` subscribes (discovery and the flush timer start),
``deactivate`` unsubscribes and writes the open chunk out (the bag stays open: a later
``activate`` appends to it), ``cleanup`` closes the bag, ``shutdown`` closes it from any
state. A transition that meets a bad path or a file-system error logs one line and fails:
``configure`` returns FAILURE (the node stays ``unconfigured``); a write error during
``deactivate`` or ``cleanup`` returns ERROR, the node releases the bag, goes back to
``unconfigured`` and, as after any file-system error, :func:`main` exits 1. The
``shutdown`` transition also ends :func:`main` (exit 0). Each ``configure`` needs a new
directory: an explicit ``output`` is used once (it is never overwritten), '' takes a new
UTC time name.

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
from functools import partial
from typing import Any

import rclpy
from rcl_interfaces.msg import SetParametersResult
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.lifecycle import LifecycleNode, State, TransitionCallbackReturn
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions

from road_id.errors import UserError
from road_id.io.bags import BagWriteError, BagWriter, WriteSummary, resolve_msg_class
from road_id.nodes.bag_recorder_params import (
    DEFAULT_TOPICS,
    EXECUTORS,
    PARAMETERS,
    RecorderConfig,
    bag_directory,
    declare_parameters,
    default_output,
    offered_qos,
    subscription_qos,
    validate_config,
)

__all__ = [
    "DEFAULT_TOPICS",
    "EXECUTORS",
    "BagRecorder",
    "RecorderConfig",
    "bag_directory",
    "default_output",
    "main",
    "offered_qos",
    "subscription_qos",
    "validate_config",
]

NODE_NAME = "bag_recorder"
DRAIN_S = 0.2  #: after a stop signal, keep taking queued messages this long (s)
FLUSH_CHECKS = 4  #: flush-timer ticks per chunk_interval_s (loss <= 1.25 intervals)
SUCCESS = TransitionCallbackReturn.SUCCESS
FAILURE = TransitionCallbackReturn.FAILURE
ERROR = TransitionCallbackReturn.ERROR


class BagRecorder(LifecycleNode):
    """Records the configured topics as a managed node; :meth:`close` ends it (see the module)."""

    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__(NODE_NAME, **node_kwargs)
        declare_parameters(self)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        get = self.get_parameter
        self.config: RecorderConfig = validate_config(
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
        self.writer: BagWriter | None = None  #: the open bag (configured and later)
        self.summary: WriteSummary | None = None  #: what the last closed bag holds
        self.failure: BagWriteError | None = None  #: set when the file system failed
        self.transition_error: UserError | None = None  #: why the last transition failed
        self.finished = False  #: shut down (finalized): nothing left to do
        self._recording = False
        self._pending: set[str] = set()
        self._recording_subs: dict[str, Any] = {}
        self._timer: Any = None
        self._flush_timer: Any = None
        self._lock = threading.Lock()
        if bool(get("autostart").value):
            for trigger in (self.trigger_configure, self.trigger_activate):
                if trigger() != SUCCESS:
                    error = self.transition_error or UserError("bag_recorder failed to start")
                    self.destroy_node()
                    raise error

    # ------------------------------------------------------------------ transitions
    def on_configure(self, state: State) -> TransitionCallbackReturn:
        """Open a new bag: its directory, first file and metadata.yaml."""
        try:
            out = bag_directory(self.config)
            writer = BagWriter(
                out,
                max_duration_s=self.config.max_duration_s,
                max_size_bytes=int(self.config.max_size_mb * 1e6),
                compression=self.config.compression,
                chunk_interval_s=self.config.chunk_interval_s,
                custom_data={"recorder": f"road_id {NODE_NAME}"},
            )
            writer.open()
        except UserError as exc:
            return self._refuse("configure", exc, FAILURE)
        with self._lock:
            self.writer, self.failure, self.summary = writer, None, None
            self._pending = {self.resolve_topic_name(t) for t in self.config.topics}
        self.get_logger().info(f"opened bag {out} for {sorted(self._pending)}")
        return SUCCESS

    def on_activate(self, state: State) -> TransitionCallbackReturn:
        """Start recording: subscribe to the topics found, look for the others."""
        with self._lock:
            if self.writer is None or self.failure is not None:
                return self._refuse("activate", UserError("no open bag to record into"), FAILURE)
            self._recording = True
        self._timer = self.create_timer(self.config.discovery_period_s, self._discover)
        # An idle recorder must also write its open chunk out, or a crash loses it.
        if self.config.chunk_interval_s:
            period = max(self.config.chunk_interval_s / FLUSH_CHECKS, 0.01)
            self._flush_timer = self.create_timer(period, self._flush)
        self.get_logger().info(f"recording into {self.writer.path}")
        self._discover()
        return SUCCESS

    def on_deactivate(self, state: State) -> TransitionCallbackReturn:
        """Stop recording and write the open chunk out; the bag stays open."""
        self._stop_recording()
        writer = self.writer
        if writer is None:
            return SUCCESS
        try:
            writer.flush()
        except BagWriteError as exc:
            with self._lock:
                self._fail(exc)
            return self._refuse("deactivate", exc, ERROR)
        self.get_logger().info(
            f"paused; {writer.message_count} messages in {writer.path} so far, all on disk"
        )
        return SUCCESS

    def on_cleanup(self, state: State) -> TransitionCallbackReturn:
        """Close the bag (summary, footer, metadata.yaml)."""
        return self._close_bag("cleanup", ERROR)

    def on_shutdown(self, state: State) -> TransitionCallbackReturn:
        """Close the bag from any state; the node has nothing left to do."""
        self.finished = True
        return self._close_bag("shutdown", FAILURE)

    def on_error(self, state: State) -> TransitionCallbackReturn:
        """Release what a failed transition left (back to unconfigured)."""
        self._close_bag("error processing", SUCCESS)
        return SUCCESS

    def _refuse(
        self, transition: str, exc: Exception, result: TransitionCallbackReturn
    ) -> TransitionCallbackReturn:
        """Log why a transition failed (one line) and return ``result``."""
        self.transition_error = exc if isinstance(exc, UserError) else UserError(str(exc))
        self.get_logger().error(f"{transition} failed: {exc}")
        return result

    def _stop_recording(self) -> None:
        """Unsubscribe and stop the timers; recorded topics become pending again."""
        with self._lock:
            self._recording = False
            subs = list(self._recording_subs.items())
            self._recording_subs.clear()
            self._pending.update(topic for topic, _ in subs)
        for _, sub in subs:
            self.destroy_subscription(sub)
        for timer in (self._timer, self._flush_timer):
            if timer is not None:
                self.destroy_timer(timer)
        self._timer = self._flush_timer = None

    def _close_bag(
        self, transition: str, on_write_error: TransitionCallbackReturn
    ) -> TransitionCallbackReturn:
        self._stop_recording()
        with self._lock:
            writer, self.writer = self.writer, None
        if writer is None:
            return SUCCESS
        result = SUCCESS
        try:
            summary = writer.close()
        except BagWriteError as exc:
            with self._lock:
                self._fail(exc)
            result = self._refuse(transition, exc, on_write_error)
            summary = writer.close()  # after the failure: what was completed
        self.summary = summary
        self._log_summary(summary)
        return result

    def _log_summary(self, summary: WriteSummary) -> None:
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
        for topic in sorted(self._pending - set(summary.topic_counts)):
            log.warning(f"  {topic}: never published, not recorded")

    # ------------------------------------------------------------------ discovery
    def _discover(self) -> None:
        with self._lock:
            if not self._recording or self.writer is None or not self._pending:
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
                    # The same topic again (after a deactivate) keeps its first spec.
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
            if not self._pending and self._timer is not None:
                self._timer.cancel()

    def _on_message(self, topic: str, data: bytes) -> None:
        stamp = self.get_clock().now().nanoseconds
        with self._lock:
            if not self._recording or self.writer is None or self.failure is not None:
                return
            try:
                self.writer.write(topic, stamp, data)
            except BagWriteError as exc:
                self._fail(exc)

    def _flush(self) -> None:
        with self._lock:
            if not self._recording or self.writer is None or self.failure is not None:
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
        fixed = [p.name for p in params if p.name in PARAMETERS]
        if not fixed:
            return SetParametersResult(successful=True)
        names = ", ".join(fixed)
        return SetParametersResult(
            successful=False,
            reason=f"bag_recorder parameters are read-only ({names}); "
            "restart the node to change them",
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

    def close(self) -> WriteSummary | None:
        """Shut the node down (closing the bag) from any state; idempotent.

        Returns what the last closed bag holds (None if none was opened).
        """
        if not self.finished:
            self.trigger_shutdown()
        return self.summary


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
        # Ends on a signal, a write failure, or 'ros2 lifecycle set bag_recorder shutdown'.
        while not stop.is_set() and rclpy.ok() and node.failure is None and not node.finished:
            executor.spin_once(timeout_sec=0.1)
        # Take what arrived before the signal but is still queued in the middleware.
        deadline = time.monotonic() + DRAIN_S
        while (
            rclpy.ok()
            and time.monotonic() < deadline
            and node.failure is None
            and not node.finished
        ):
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
