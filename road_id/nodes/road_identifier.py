"""``road_identifier`` node: body vibration in, road profile and roughness out, online.

Thin wrapper over :class:`road_id.identification.online.OnlineIdentifier` (the sliding-window
identifier) and :class:`road_id.roughness.StreamingRoughness`.

Subscribes: ``imu/data_raw`` (sensor_msgs/Imu, REP 145; parameter ``input: imu``, the default) or
``body/accel`` (geometry_msgs/AccelStamped; ``input: accel``), and ``odom`` (nav_msgs/Odometry,
forward speed = twist.linear.x) unless ``speed_kmh`` > 0 fixes the speed.
Publishes: ``road/profile`` (sensor_msgs/PointCloud2 in ``odom``: each newly identified stretch,
x = distance, y = +-track/2, z = elevation, sigma), ``road/roughness`` (diagnostic_msgs/
DiagnosticArray, one status per track for each completed segment: IRI, Gd(n0), ISO class) and
``/diagnostics`` (input rate, invalid/out-of-order/dropped counts, resets, processing time,
latency, out-of-distribution share).

Input handling: NaN/Inf samples are masked (the gap is reported, nothing NaN is published);
out-of-order stamps are dropped and counted; a stamp gap up to ``max_gap_s`` is bridged with
masked samples, a longer gap or a backward time jump resets the identifier; standstill holds
(no new road); IMU samples wait (up to ``odom_timeout_s``) for the first odometry.
"""
from __future__ import annotations

import queue
import threading
import time
from collections import deque
from collections.abc import Sequence

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import AccelStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import SetParametersResult
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from sensor_msgs.msg import Imu, PointCloud2

from msg_adapters import (RoughnessSegment, StatusSpec, diagnostic_array, header_stamp_ns, profile_to_cloud,
                          roughness_to_msg, speed_from_odometry)
from road_id.errors import UserError
from road_id.identification import registry
from road_id.identification.identify import build_identifier
from road_id.identification.online import OnlineIdentifier
from road_id.nodes.startup import start_node
from road_id.nodes.vehicle_simulator import sensor_qos
from road_id.signals import StreamingImuConverter
from road_id.model.vehicle import load_vehicle

PARAMETERS: dict[str, object] = {
    "input": "imu",              # 'imu' (imu/data_raw) or 'accel' (body/accel)
    "method": "grnn",
    "model_file": "",            # '' = the packaged default model for the vehicle
    "vehicle_file": "",
    "use_roll": False,           # needs roll: gyro x (imu) or angular.x (accel)
    "speed_kmh": 0.0,            # > 0: fixed speed instead of odometry
    "input_rate_hz": 1000.0,
    "update_period_s": 0.25,
    "segment_m": 100.0,
    # Gd(n0) is fitted inside the estimate's pass band: its 0.5 m and 30 m edges are attenuated.
    "iso_fit_band_m": [1.0, 20.0],
    "max_gap_s": 0.5,
    "odom_timeout_s": 5.0,
    "diagnostics_period_s": 1.0,
    "qos_depth": 1000,
    "qos_reliability": "best_effort",  # input QoS: best_effort matches any publisher; reliable needs reliable ones
    "frame_id": "odom",
}
READ_ONLY = {"input", "method", "model_file", "vehicle_file", "use_roll", "input_rate_hz", "qos_depth",
             "qos_reliability", "segment_m", "iso_fit_band_m"}


def check_parameter(name: str, value: object) -> str | None:
    """A reason ``value`` is not acceptable for ``name``, or None."""
    if name == "input" and value not in ("imu", "accel"):
        return "input must be 'imu' or 'accel'"
    if name == "method" and value not in registry.names():
        return f"method must be one of {', '.join(registry.names())}"
    if name in ("input_rate_hz", "update_period_s", "segment_m", "max_gap_s", "odom_timeout_s",
                "diagnostics_period_s") and not float(value) > 0:
        return f"{name} must be > 0"
    if name == "speed_kmh" and float(value) < 0:
        return "speed_kmh must be >= 0 (0 = use odometry)"
    if name == "iso_fit_band_m" and (len(value) != 2 or not 0 < float(value[0]) < float(value[1])):
        return "iso_fit_band_m must be [shortest, longest] wavelength in m, 0 < shortest < longest"
    if name == "qos_depth" and int(value) < 1:
        return "qos_depth must be >= 1"
    if name == "qos_reliability" and value not in ("best_effort", "reliable"):
        return "qos_reliability must be 'best_effort' or 'reliable'"
    return None


class RoadIdentifier(Node):
    def __init__(self, **kwargs) -> None:
        super().__init__("road_identifier", **kwargs)
        for name, default in PARAMETERS.items():
            self.declare_parameter(name, default)
        self.p = {name: self.get_parameter(name).value for name in PARAMETERS}
        for name, value in self.p.items():
            reason = check_parameter(name, value)
            if reason:
                raise UserError(f"road_identifier: {reason}")
        self.add_on_set_parameters_callback(self._on_set)
        self.vehicle = load_vehicle(self.p["vehicle_file"] or None)
        self.identifier = self._make_identifier()
        self.imu_converter = StreamingImuConverter(float(self.p["input_rate_hz"]))
        self.roughness = self._make_roughness()
        qos = sensor_qos(int(self.p["qos_depth"]), str(self.p["qos_reliability"]))
        if self.p["input"] == "imu":
            self.create_subscription(Imu, "imu/data_raw", self._on_imu, qos)
        else:
            self.create_subscription(AccelStamped, "body/accel", self._on_accel, qos)
        if float(self.p["speed_kmh"]) <= 0:
            self.create_subscription(Odometry, "odom", self._on_odom, qos)
        self.pub_profile = self.create_publisher(PointCloud2, "road/profile", 100)
        self.pub_roughness = self.create_publisher(DiagnosticArray, "road/roughness", 100)
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.create_timer(float(self.p["diagnostics_period_s"]), self._publish_diagnostics)
        self.speed: float | None = float(self.p["speed_kmh"]) / 3.6 if float(self.p["speed_kmh"]) > 0 else None
        self.odom: tuple[float, float] | None = None  # (stamp s, distance m) of the latest odometry
        self.pending: deque = deque()
        self.last_t: float | None = None
        self.counts = {"received": 0, "invalid": 0, "out_of_order": 0, "dropped": 0, "resets": 0, "published": 0,
                       "errors": 0}
        self.callback_s: deque = deque(maxlen=20_000)
        self.update_s: deque = deque(maxlen=2_000)
        self.latency_s: deque = deque(maxlen=2_000)
        self._rate_window: deque = deque(maxlen=2_000)
        self.published_points = 0
        self._batch: list = []
        self._work: queue.SimpleQueue | None = None  # set by start_worker(); None = identify in the callback
        self._cpu0 = (time.process_time(), time.monotonic())
        self._batch_n = max(1, int(0.02 * float(self.p["input_rate_hz"])))
        self.get_logger().info(f"identifying with {self.identifier.method} "
                               f"({'roll' if self.identifier.use_roll else 'no roll'}), latency "
                               f"{self.identifier.latency_s:.2f} s, input {self.p['input']}")

    # ------------------------------------------------------------------ setup
    def _make_identifier(self) -> OnlineIdentifier:
        model_file = self.p["model_file"] or None
        if model_file is None and registry.entry(self.p["method"]).learned:
            self.get_logger().info("loading the default model (training it on first use)")
        # A model file carries its own method and roll choice.
        identifier = build_identifier(
            self.vehicle, model_path=model_file,
            method=None if model_file else self.p["method"],
            use_roll=None if model_file else bool(self.p["use_roll"]))
        return OnlineIdentifier(identifier, float(self.p["input_rate_hz"]),
                                update_s=float(self.p["update_period_s"]))

    def _make_roughness(self):
        from road_id.roughness import StreamingRoughness

        tracks = ("left", "right") if self.identifier.use_roll else ("single",)
        band = tuple(float(v) for v in self.p["iso_fit_band_m"])
        return StreamingRoughness(self.identifier.dx_m, tracks=tracks, segment_m=float(self.p["segment_m"]),
                                  band_wavelength_m=band)

    def _on_set(self, params) -> SetParametersResult:
        for param in params:
            if param.name in READ_ONLY:
                return SetParametersResult(successful=False,
                                           reason=f"{param.name} is read at start-up; restart the node to change it")
            reason = check_parameter(param.name, param.value)
            if reason:
                return SetParametersResult(successful=False, reason=reason)
        for param in params:
            self.p[param.name] = param.value
            if param.name == "update_period_s":
                self.identifier.update_s = float(param.value)
        return SetParametersResult(successful=True)

    # ------------------------------------------------------------------ callbacks
    def _on_odom(self, msg: Odometry) -> None:
        u = speed_from_odometry(msg)
        if np.isfinite(u) and u >= 0:
            self.speed = float(u)
            self.odom = (header_stamp_ns(msg.header) * 1e-9, float(msg.pose.pose.position.x))
            self._drain_pending()

    def _on_imu(self, msg: Imu) -> None:
        start = time.perf_counter()
        t = header_stamp_ns(msg.header) * 1e-9
        a, w = msg.linear_acceleration, msg.angular_velocity
        self._accept(t, ("imu", a.z, w.x, w.y))
        self.callback_s.append(time.perf_counter() - start)

    def _on_accel(self, msg: AccelStamped) -> None:
        start = time.perf_counter()
        t = header_stamp_ns(msg.header) * 1e-9
        acc = msg.accel
        self._accept(t, ("accel", acc.linear.z, acc.angular.x, acc.angular.y))
        self.callback_s.append(time.perf_counter() - start)

    def _accept(self, t: float, sample: tuple) -> None:
        self.counts["received"] += 1
        self._rate_window.append(time.monotonic())
        if self.speed is None:
            self.pending.append((t, sample))
            while self.pending and self.pending[-1][0] - self.pending[0][0] > float(self.p["odom_timeout_s"]):
                self.pending.popleft()
                self.counts["dropped"] += 1
            return
        self._process(t, sample, self.speed)

    def _drain_pending(self) -> None:
        while self.pending:
            t, sample = self.pending.popleft()
            self._process(t, sample, self.speed)

    def _process(self, t: float, sample: tuple, speed: float) -> None:
        dt_nominal = 1.0 / float(self.p["input_rate_hz"])
        if self.last_t is not None:
            dt = t - self.last_t
            if dt < -1.0:
                self._reset(f"time jumped back by {-dt:.2f} s")
            elif dt <= 0:
                self.counts["out_of_order"] += 1
                return
            elif dt > float(self.p["max_gap_s"]):
                self._reset(f"{dt:.2f} s gap in the input")
            elif dt > 1.5 * dt_nominal:
                # Bridge a short gap with masked samples so the sample grid stays uniform.
                for k in range(1, int(round(dt / dt_nominal))):
                    self._feed(self.last_t + k * dt_nominal, (None, np.nan, np.nan, np.nan), speed)
        self.last_t = t
        self._feed(t, sample, speed)

    def _feed(self, t: float, sample: tuple, speed: float) -> None:
        self._batch.append((t, speed, *sample[1:]))
        if len(self._batch) >= self._batch_n:
            self._flush_batch()

    def _flush_batch(self) -> None:
        """Hand the queued samples on as one block: to the worker thread when running, else identify now."""
        if not self._batch:
            return
        arr = np.array(self._batch, dtype=float)
        self._batch = []
        odom = self.odom
        if self._work is not None:
            self._work.put(("samples", arr, odom))
        else:
            self._identify(arr, odom)

    def _identify(self, arr: np.ndarray, odom: tuple[float, float] | None) -> None:
        """Convert and identify a block of samples (per-sample numpy calls cost more than the maths)."""
        times, speeds = arr[:, 0], arr[:, 1]
        if self.p["input"] == "accel":
            body = arr[:, 2:5]
        else:
            times, speeds, body = self.imu_converter.push(times, speeds, arr[:, 2], arr[:, 3], arr[:, 4])
            if times.size == 0:
                return
        cols = [0, 1, 2] if self.identifier.use_roll else [0, 2]
        self.counts["invalid"] += int((~np.all(np.isfinite(body[:, cols]), axis=1)).sum())
        start_d = None
        if odom is not None:  # distances in the odom frame: odometry's x extrapolated with the speed
            start_d = odom[1] + float(speeds[0]) * (float(times[0]) - odom[0])
        start = time.perf_counter()
        stretches = self.identifier.push(times, speeds, body, distance_start_m=start_d)
        if stretches:
            self.update_s.append(time.perf_counter() - start)
        for est in stretches:
            self._publish(est, times[-1])

    def _reset(self, why: str) -> None:
        self.get_logger().warning(f"resetting the identifier: {why}")
        self.counts["resets"] += 1
        self._flush_batch()
        self.last_t = None
        if self._work is not None:
            self._work.put(("reset", None, None))
        else:
            self._reset_state()

    def _reset_state(self) -> None:
        self.identifier.reset()
        self.imu_converter.reset()
        # The roughness stream is kept: placed by distance, it closes the open segment as partial
        # when the distance jumps back (or far ahead) after the reset, instead of losing it.

    # ------------------------------------------------------------------ worker
    def start_worker(self) -> None:
        """Identify in a worker thread, so message callbacks only queue samples (a few microseconds)
        and never wait for a sliding-window update (10-20 ms every 0.25 s)."""
        self._work = queue.SimpleQueue()
        self._worker = threading.Thread(target=self._run_worker, name="road_identifier-worker", daemon=True)
        self._worker.start()

    def stop_worker(self, timeout_s: float = 5.0) -> None:
        if self._work is not None:
            self._flush_batch()
            self._work.put(("stop", None, None))
            self._worker.join(timeout_s)
            self._work = None

    def _run_worker(self) -> None:
        while True:
            kind, arr, odom = self._work.get()
            if kind == "stop":
                return
            try:
                if kind == "reset":
                    self._reset_state()
                else:
                    self._identify(arr, odom)
            except Exception as exc:  # keep identifying; the failure is logged, never silent
                self.counts["errors"] += 1
                self.get_logger().error(f"identification failed on a block of {len(arr)} samples: {exc!r}")

    # ------------------------------------------------------------------ output
    def _publish(self, est, latest_t: float) -> None:
        if len(est) == 0:
            return
        stamp = int(round(latest_t * 1e9))
        half = self.vehicle.track_m / 2
        self.pub_profile.publish(profile_to_cloud(stamp, est.distance_m, est.left_m, est.right_m, half,
                                                  np.maximum(est.sigma_left_m, 0), np.maximum(est.sigma_right_m, 0),
                                                  frame_id=self.p["frame_id"]))
        self.counts["published"] += 1
        self.published_points += len(est)
        self.latency_s.append(latest_t - float(est.time_s[-1]))
        samples = ({"left": est.left_m, "right": est.right_m} if self.identifier.use_roll
                   else {"single": est.avg_m})
        rows = self.roughness.push(samples, est.distance_m)  # placed by the profile's distance
        if rows:
            segs = [RoughnessSegment(start_m=r.start_m, end_m=r.end_m, track=r.track, iri_m_per_km=r.iri_m_per_km,
                                     gd_n0_m3=r.gd_n0_m3, iso_class=r.iso_class) for r in rows]
            self.pub_roughness.publish(roughness_to_msg(stamp, segs))

    def _publish_diagnostics(self) -> None:
        now = time.monotonic()
        recent = [x for x in self._rate_window if now - x <= 1.0]
        cb = np.array(self.callback_s) if self.callback_s else np.zeros(1)
        up = np.array(self.update_s) if self.update_s else np.zeros(1)
        stats = self.identifier.stats
        level = "OK"
        message = "identifying"
        if self.speed is None:
            level, message = "WARN", "waiting for odometry"
        elif self.counts["received"] == 0:
            level, message = "WARN", "no input"
        elif stats.out_of_distribution > 0.05:
            level, message = "WARN", "input outside the training data"
        values = {**self.counts, "input_rate_hz": float(len(recent)), "method": self.identifier.method,
                  "callback_p50_ms": 1e3 * float(np.percentile(cb, 50)),
                  "callback_p99_ms": 1e3 * float(np.percentile(cb, 99)),
                  "update_p50_ms": 1e3 * float(np.percentile(up, 50)),
                  "update_p99_ms": 1e3 * float(np.percentile(up, 99)),
                  "estimate_latency_s": float(np.median(self.latency_s)) if self.latency_s else 0.0,
                  "out_of_distribution_share": float(stats.out_of_distribution),
                  "profile_points": self.published_points,
                  "cpu_share": (time.process_time() - self._cpu0[0]) / max(1e-9, time.monotonic() - self._cpu0[1])}
        self.pub_diag.publish(diagnostic_array(self.get_clock().now().nanoseconds,
                                               [StatusSpec(name="road_id: road_identifier", hardware_id="road_id",
                                                           level=level, message=message, values=values)]))


def main(args: Sequence[str] | None = None) -> int:
    node = start_node(RoadIdentifier, args)
    if node is None:
        return 2
    from rclpy.experimental import EventsExecutor

    # Several times less CPU per message than the SingleThreadedExecutor, which cannot keep up with a
    # 1 kHz IMU on a loaded machine. Its spin() dispatched nothing in this rclpy build; spin_once does.
    executor = EventsExecutor()
    executor.add_node(node)
    node.start_worker()
    try:
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.stop_worker()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
