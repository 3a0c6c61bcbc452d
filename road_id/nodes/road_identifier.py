"""``road_identifier`` node: body vibration in, road profile and roughness out, online.

Thin wrapper over :class:`road_id.identification.online.OnlineIdentifier` (the sliding-window
identifier) and :class:`road_id.roughness.StreamingRoughness`.

Subscribes: ``imu/data_raw`` (sensor_msgs/Imu, REP 145; parameter ``input: imu``, the default) or
``body/accel`` (geometry_msgs/AccelStamped; ``input: accel``), and ``odom`` (nav_msgs/Odometry,
forward speed = twist.linear.x) unless ``speed_kmh`` > 0 fixes the speed, and with odometry
``fix`` (sensor_msgs/NavSatFix, optional: segment coordinates, :mod:`.road_identifier_position`).

Conversion as offline (``road-id identify BAG``): all six IMU channels (sensor frame) go through
:class:`road_id.streaming.ImuStreamConverter` at the vehicle's IMU pose (lever arm and mounting
rotation; the parameters ``imu_position_m`` and ``imu_orientation_rpy_rad`` override the YAML),
body accelerations through :class:`road_id.streaming.BodyStreamConverter`; the resampler's
validity and the IMU's own channels reach the identifier (the model-based one measures them).
Publishes: ``road/profile`` (sensor_msgs/PointCloud2 in ``odom``: each newly identified stretch,
x = distance, y = +-track/2, z = elevation, sigma), ``road/roughness`` (diagnostic_msgs/
DiagnosticArray, one status per track for each completed segment: IRI, Gd(n0), ISO class) and
``/diagnostics`` (input rate, invalid/out-of-order/dropped counts, resets, processing time,
latency, out-of-distribution share; with ``calibrate:=true`` a second status, the online
calibration's: :mod:`.road_identifier_calibration`).

Input handling: NaN/Inf samples are masked and counted (nothing NaN is published); finite values
beyond the sensor's full scale (:mod:`road_id.plausibility`) are masked and counted the same way;
out-of-order stamps are dropped and counted; the input's rate is measured from the stamps of
each record's first 2 s and used in place of ``input_rate_hz`` (a sensor's clock is rarely
exactly nominal), or, when it is off by more than a few per cent, the record is refused with an
ERROR naming both rates; a stamp gap up to ``max_gap_s`` goes to the
resampler (a few missing samples are bridged, more are masked, as offline), a longer gap or a
backward time jump resets the identifier; standstill holds
(no new road); IMU samples wait (up to ``odom_timeout_s``) for the first odometry, and for fresh
odometry when it goes stale (older than ``odom_stale_s``): no road is produced on an old speed.
``/diagnostics`` is WARN or ERROR with the reason whenever any of this happens
(:func:`road_id.nodes.common.health.identifier_status`). When the input stops for
``idle_flush_s``, the road still held is published (:mod:`.road_identifier_worker`).
"""

from __future__ import annotations

import dataclasses
import queue
import time
from collections import deque
from collections.abc import Sequence

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import AccelStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import Imu, PointCloud2

from msg_adapters import (
    header_stamp_ns,
    speed_from_odometry,
)
from road_id.errors import ConfigError, UserError
from road_id.identification import registry
from road_id.identification.identify import build_identifier
from road_id.identification.online import OnlineIdentifier
from road_id.model.vehicle import ImuPose, Vehicle, load_vehicle
from road_id.nodes.common.health import (
    CounterWindow,
)
from road_id.nodes.common.parameters import (
    check_value,
    coerce,
    declare_all,
    descriptor,
    live_parameters,
)
from road_id.nodes.road_identifier_calibration import IdentifierCalibration
from road_id.nodes.road_identifier_outputs import IdentifierOutputs
from road_id.nodes.road_identifier_params import POSE_SPECS, SPECS, check_combination
from road_id.nodes.road_identifier_position import IdentifierPosition
from road_id.nodes.road_identifier_worker import IdentifierWorker
from road_id.nodes.startup import StopRequest, run_node
from road_id.nodes.vehicle_simulator import sensor_qos
from road_id.plausibility import beyond_range
from road_id.roughness import StreamingRoughness
from road_id.streaming import BodyStreamConverter, ImuStreamConverter, RateGate


class RoadIdentifier(
    IdentifierWorker, IdentifierOutputs, IdentifierCalibration, IdentifierPosition, Node
):
    """Vibration in, road out; :meth:`start_worker` moves identification off the callbacks."""

    def __init__(self, **kwargs) -> None:
        super().__init__("road_identifier", **kwargs)
        self.p = declare_all(self, SPECS)
        reason = check_combination(self.p)
        if reason:
            raise UserError(f"road_identifier: {reason}")
        self._load_route()
        live_parameters(self, SPECS, self.p, self._apply, self._refuse_live)
        self.vehicle = self._posed_vehicle(load_vehicle(self.p["vehicle_file"] or None))
        self.identifier = self._make_identifier()
        self.converter = self._make_converter(float(self.p["input_rate_hz"]))
        if self.p["input"] == "imu":
            layout = self.converter.layout
            self._used = np.concatenate([layout.sensor_force, layout.sensor_gyro])
        else:
            self._used = np.array([True, self.identifier.use_roll, True])
        # The input's own rate, measured from the stamps of each record's first 2 s: the
        # converter takes it, as offline takes a record's own (resampling.nominal_period_s).
        self.rate_gate = RateGate(float(self.p["input_rate_hz"]))
        self.roughness: StreamingRoughness | None = None  # made at the first published stretch
        qos = sensor_qos(int(self.p["qos_depth"]), str(self.p["qos_reliability"]))
        if self.p["input"] == "imu":
            self.create_subscription(Imu, "imu/data_raw", self._on_imu, qos)
        else:
            self.create_subscription(AccelStamped, "body/accel", self._on_accel, qos)
        self.uses_odometry = float(self.p["speed_kmh"]) <= 0
        if self.uses_odometry:
            self.create_subscription(Odometry, "odom", self._on_odom, qos)
        self._setup_position(qos)
        self.pub_profile = self.create_publisher(PointCloud2, "road/profile", 100)
        self.pub_roughness = self.create_publisher(DiagnosticArray, "road/roughness", 100)
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.diag_timer = self.create_timer(
            float(self.p["diagnostics_period_s"]), self._publish_diagnostics
        )
        self.speed: float | None = None if self.uses_odometry else float(self.p["speed_kmh"]) / 3.6
        self.odom: tuple[float, float] | None = None  # (stamp s, distance m), latest odometry
        self.pending: deque = deque()
        self.last_t: float | None = None
        self.counts = {
            "received": 0,
            "invalid": 0,
            "implausible": 0,
            "bridged": 0,
            "out_of_order": 0,
            "dropped": 0,
            "resets": 0,
            "published": 0,
            "errors": 0,
            "segments_dropped": 0,
            "refused": 0,
        }
        self.last_error = ""
        self.last_reset = ""
        self.callback_s: deque = deque(maxlen=20_000)
        self.update_s: deque = deque(maxlen=2_000)
        self.latency_s: deque = deque(maxlen=2_000)
        self.published_points = 0
        self.newest_input_t: float | None = None  # stamp of the newest sample received (s)
        self.identified_t: float | None = None  # stamp of the newest sample identified (s)
        self.last_output_wall: float | None = None  # monotonic time of the newest profile
        self.feeding_since_wall: float | None = None  # road output expected since (monotonic)
        self.last_input_wall: float | None = None  # monotonic time of the newest sample
        self._idle_flushed = False  # the road held was published since the newest sample
        self._batch: list = []
        self._work: queue.SimpleQueue | None = (
            None  # set by start_worker(); None = identify in the callback
        )
        self._cpu0 = (time.process_time(), time.monotonic())
        self._window = CounterWindow(self.counts, time.monotonic())
        self._batch_n = max(1, int(0.02 * float(self.p["input_rate_hz"])))
        self.status: tuple[str, str] = ("OK", "starting")
        self.get_logger().info(
            f"identifying with {self.identifier.method} "
            f"({'roll' if self.identifier.use_roll else 'no roll'}), latency "
            f"{self.identifier.latency_s:.2f} s, input {self.p['input']}"
        )

    # ------------------------------------------------------------------ setup
    def _posed_vehicle(self, vehicle: Vehicle) -> Vehicle:
        """Return the vehicle with the IMU pose parameters, where set, in place of the YAML's."""
        label = self.get_name()
        pose = {}
        for name, spec in POSE_SPECS.items():
            value = self.declare_parameter(
                name, Parameter.Type.DOUBLE_ARRAY, descriptor(name, spec)
            ).value
            if value is None:
                continue
            reason = check_value(name, spec, value)
            if reason is None and len(value) != 3:
                reason = f"{name} must be three numbers, got {list(value)!r}"
            if reason:
                raise UserError(f"{label}: {reason}")
            pose[name] = tuple(coerce(spec, value))
        if not pose:
            return vehicle
        try:
            ImuPose(
                pose.get("imu_position_m", vehicle.imu_position_m),
                pose.get("imu_orientation_rpy_rad", vehicle.imu_orientation_rpy_rad),
            )
        except (ConfigError, UserError) as exc:
            raise UserError(f"{label}: parameter {' / '.join(pose)}: {exc}") from None
        return dataclasses.replace(vehicle, **pose)

    def _make_converter(self, rate_hz: float) -> ImuStreamConverter | BodyStreamConverter:
        if self.p["input"] == "imu":
            return ImuStreamConverter(rate_hz, pose=self.vehicle.imu_pose, use_roll=True)
        return BodyStreamConverter(rate_hz, use_roll=self.identifier.use_roll)

    def _make_identifier(self) -> OnlineIdentifier:
        model_file = self.p["model_file"] or None
        if model_file is None and registry.entry(self.p["method"]).learned:
            self.get_logger().info("loading the default model (training it on first use)")
        # A model file carries its own method and roll choice; the default model is trained on
        # what this node receives (IMU signals at the vehicle's IMU pose, or body accelerations).
        identifier = build_identifier(
            self.vehicle,
            model_path=model_file,
            method=None if model_file else self.p["method"],
            use_roll=None if model_file else bool(self.p["use_roll"]),
            source="imu" if self.p["input"] == "imu" else "body",
            input_rate_hz=float(self.p["input_rate_hz"]),
        )
        return OnlineIdentifier(
            self._calibrating(identifier),  # as it is unless calibrate:=true
            float(self.p["input_rate_hz"]),
            update_s=float(self.p["update_period_s"]),
        )

    def _make_roughness(self) -> StreamingRoughness:
        tracks = ("left", "right") if self.identifier.use_roll else ("single",)
        band = tuple(float(v) for v in self.p["iso_fit_band_m"])
        return StreamingRoughness(
            self.identifier.dx_m,
            tracks=tracks,
            segment_m=float(self.p["segment_m"]),
            band_wavelength_m=band,
        )

    def _refuse_live(self, name: str, value: object) -> str | None:
        if name == "speed_kmh" and self.uses_odometry != (float(value) <= 0):
            return (
                "speed_kmh switches between odometry (0) and a fixed speed (> 0) only at "
                "start-up; restart the node to switch"
            )
        return None

    def _apply(self, names) -> None:
        """Put accepted live changes into effect (after rclpy stored them)."""
        if "update_period_s" in names:
            self.identifier.update_s = float(self.p["update_period_s"])
        if "speed_kmh" in names and not self.uses_odometry:
            self.speed = float(self.p["speed_kmh"]) / 3.6
        if "diagnostics_period_s" in names:
            self.diag_timer.timer_period_ns = int(
                round(float(self.p["diagnostics_period_s"]) * 1e9)
            )
            self.diag_timer.reset()

    # ------------------------------------------------------------------ callbacks
    def _on_odom(self, msg: Odometry) -> None:
        u = speed_from_odometry(msg)
        if np.isfinite(u) and u >= 0:
            self.speed = float(u)
            self.odom = (header_stamp_ns(msg.header) * 1e-9, float(msg.pose.pose.position.x))
            self.fixes.add_odometry(*self.odom)
            self._drain_pending()

    def _on_imu(self, msg: Imu) -> None:
        start = time.perf_counter()
        t = header_stamp_ns(msg.header) * 1e-9
        a, w = msg.linear_acceleration, msg.angular_velocity
        if (
            msg.linear_acceleration_covariance[0] == -1.0
            or msg.angular_velocity_covariance[0] == -1.0
        ):  # REP 145 "no estimate": an invalid sample, as offline
            self._accept(t, (np.nan,) * 6)
        else:
            self._accept(t, (a.x, a.y, a.z, w.x, w.y, w.z))
        self.callback_s.append(time.perf_counter() - start)

    def _on_accel(self, msg: AccelStamped) -> None:
        start = time.perf_counter()
        t = header_stamp_ns(msg.header) * 1e-9
        acc = msg.accel
        self._accept(t, (acc.linear.z, acc.angular.x, acc.angular.y))
        self.callback_s.append(time.perf_counter() - start)

    def odometry_age_s(self) -> float | None:
        """How much older the newest odometry is than the newest input sample (s), or None."""
        if not self.uses_odometry or self.odom is None or self.newest_input_t is None:
            return None
        return self.newest_input_t - self.odom[0]

    def _accept(self, t: float, sample: tuple) -> None:
        self.counts["received"] += 1
        self.mark_input()
        self.newest_input_t = t
        if self.speed is None or (
            self.uses_odometry and t - self.odom[0] > float(self.p["odom_stale_s"])
        ):
            # No odometry yet, or it stopped: hold the sample until fresh odometry gives its speed.
            self.feeding_since_wall = None
            self.pending.append((t, sample))
            while self.pending and self.pending[-1][0] - self.pending[0][0] > float(
                self.p["odom_timeout_s"]
            ):
                self.pending.popleft()
                self.counts["dropped"] += 1
            return
        self._process(t, sample, self.speed)

    def _drain_pending(self) -> None:
        """Process held samples with the fresh speed; drop those older than ``odom_stale_s``."""
        oldest = self.odom[0] - float(self.p["odom_stale_s"])
        while self.pending:
            t, sample = self.pending.popleft()
            if t < oldest:
                self.counts["dropped"] += 1
                continue
            self._process(t, sample, self.speed)

    def _process(self, t: float, sample: tuple, speed: float) -> None:
        if self.last_t is not None:
            dt = t - self.last_t
            if dt < -1.0:
                self._reset(f"time jumped back by {-dt:.2f} s")
            elif dt <= 0:
                self.counts["out_of_order"] += 1
                return
            elif dt > float(self.p["max_gap_s"]):
                self._reset(f"{dt:.2f} s gap in the input")
            # a shorter gap goes to the resampler: it bridges or masks it, as offline
        self.last_t = t
        if speed > 0 and self.feeding_since_wall is None:
            self.feeding_since_wall = time.monotonic()
        elif speed <= 0:
            self.feeding_since_wall = None  # standing still: no road is due
        self._feed(t, sample, speed)

    def _feed(self, t: float, sample: tuple, speed: float) -> None:
        self._batch.append((t, speed, *sample))
        if len(self._batch) >= self._batch_n:
            self._flush_batch()

    def _flush_batch(self) -> None:
        """Hand the queued samples on as one block: to the worker if running, else identify now."""
        if not self._batch:
            return
        arr = np.array(self._batch, dtype=float)
        self._batch = []
        odom = self.odom
        if self._work is not None:
            self._work.put(("samples", arr, odom))
        else:
            self._identify(arr, odom)

    def _reject(self, raw: np.ndarray) -> np.ndarray:
        """Mask (NaN) rows with a used channel non-finite or beyond the sensor range; count."""
        if self.p["input"] == "imu":
            accel, gyro = self.p["accel_range_mps2"], self.p["gyro_range_radps"]
            limits = np.array([accel] * 3 + [gyro] * 3, dtype=float)
        else:
            angular = self.p["angular_accel_range_radps2"]
            limits = np.array([self.p["accel_range_mps2"], angular, angular], dtype=float)
        used = raw[:, self._used]
        invalid = ~np.all(np.isfinite(used), axis=1)
        implausible = beyond_range(used, limits[self._used])
        self.counts["invalid"] += int(invalid.sum())
        n_out = int(implausible.sum())
        if n_out:
            self.counts["implausible"] += n_out
            worst = float(np.max(np.abs(used[implausible])))
            self.get_logger().warning(
                f"{n_out} sample(s) beyond the sensor range masked (|value| up to {worst:.3g})",
                throttle_duration_sec=5.0,
            )
            raw = raw.copy()
            raw[implausible] = np.nan
        return raw

    def _identify(self, arr: np.ndarray, odom: tuple[float, float] | None) -> None:
        """Convert and identify a block of samples, once the input's rate is measured.

        Until then the blocks are held. A rate off ``input_rate_hz`` by more than the identifier
        allows (:func:`road_id.streaming.rate_mismatch`) refuses the record: ERROR with the
        reason, nothing identified, the samples counted as refused.
        """
        gate = self.rate_gate
        refused, known, fault = gate.n_refused, gate.rate_hz is not None, gate.fault
        ready = gate.push(arr[:, 0], (arr, odom))
        self.counts["refused"] += gate.n_refused - refused
        if gate.fault and not fault:
            self.get_logger().error(f"not identifying: {gate.fault}")
        if ready and not known:
            self.get_logger().info(f"input measured at {gate.rate_hz:.3f} Hz from its stamps")
            self.converter = self._make_converter(gate.rate_hz)
        for block, block_odom in ready:
            self._convert_and_identify(block, block_odom)

    def _convert_and_identify(self, arr: np.ndarray, odom: tuple[float, float] | None) -> None:
        """Convert and identify a block of samples; per-sample numpy calls cost more."""
        raw = self._reject(arr[:, 2:])
        if self.p["input"] == "imu":
            chunk = self.converter.push(arr[:, 0], arr[:, 1], raw[:, :3], raw[:, 3:])
        else:
            chunk = self.converter.push(arr[:, 0], arr[:, 1], raw)
        # missing samples the resampler filled: bridged (short gaps) or masked (longer ones)
        rate = self.rate_gate.rate_hz
        self.counts["bridged"] += chunk.gaps.bridged_samples + sum(
            max(0, int(round((b - a) * rate)) - 1) for a, b in chunk.gaps.long_gaps
        )
        self.identified_t = float(arr[-1, 0])
        if not len(chunk):
            return
        start_d = None
        if odom is not None:  # distances in the odom frame: odometry's x extrapolated
            start_d = odom[1] + float(chunk.speed_mps[0]) * (float(chunk.time_s[0]) - odom[0])
        start = time.perf_counter()
        stretches = self.identifier.push(
            chunk.time_s,
            chunk.speed_mps,
            chunk.body_acc,
            distance_start_m=start_d,
            valid=chunk.valid,
            imu=chunk.imu,
        )
        if stretches:
            self.update_s.append(time.perf_counter() - start)
        for est in stretches:
            self._publish(est, chunk.time_s[-1])

    def _reset(self, why: str) -> None:
        self.get_logger().warning(f"resetting the identifier: {why}")
        self.counts["resets"] += 1
        self.last_reset = why
        self._flush_batch()
        self.last_t = None
        self.feeding_since_wall = None
        if self._work is not None:
            self._work.put(("reset", None, None))
        else:
            self._reset_state()

    def _reset_state(self) -> None:
        self._publish_tail()  # the road before the gap is final: publish it, never drop it
        self.identifier.reset()
        self.converter.reset()
        self.rate_gate.reset()


def _spin(node: RoadIdentifier, stop: StopRequest) -> None:
    from rclpy.experimental import EventsExecutor

    # Several times less CPU per message than the SingleThreadedExecutor, which cannot keep up
    # with a 1 kHz IMU on a loaded machine. Its spin() dispatched nothing in this rclpy build;
    # spin_once does.
    executor = EventsExecutor()
    executor.add_node(node)
    node.start_worker()
    try:
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.1)
            node.check_idle()
    finally:
        node.stop_worker()  # before the context goes: the worker still publishes what it finishes
        executor.shutdown(timeout_sec=1.0)


def main(args: Sequence[str] | None = None) -> int:
    """Run the node (the ``road_identifier`` executable); return the exit status."""
    return run_node(RoadIdentifier, args, _spin)


if __name__ == "__main__":
    raise SystemExit(main())
