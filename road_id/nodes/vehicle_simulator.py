"""``vehicle_simulator`` node: the 7-DOF car driving an ISO 8608 road, published like a real vehicle.

Thin wrapper over :class:`road_id.model.simulation.DriveStream`: parameters in, messages out.

Publishes (sensor-data QoS: best effort, keep-last ``qos_depth``):

================ =============================== =========== =======================================
topic            type                            frame       content
================ =============================== =========== =======================================
``imu/data_raw`` sensor_msgs/Imu                 imu_link    specific force with +g, gyro (REP 145)
``body/accel``   geometry_msgs/AccelStamped      base_link   linear.z = z5'', angular.x/y = z6''/z7''
``odom``         nav_msgs/Odometry               odom        pose x = distance, twist x = speed
``road/truth``   sensor_msgs/PointCloud2         odom        true front-track profile just driven
``/clock``       rosgraph_msgs/Clock                         simulated time (``publish_clock``)
================ =============================== =========== =======================================

Timing: a deadline loop publishes each sample when its simulated time is due
(``time_scale`` = 1 is real time, 10 is ten times faster; stamps always carry simulated time
from the start epoch, so downstream nodes see a consistent 1/rate spacing). A plain rclpy timer
falls short at 500 Hz and above; the loop sleeps to absolute deadlines and catches up in bursts.
"""
from __future__ import annotations

import threading
import time
from collections.abc import Sequence

import numpy as np
import rclpy
from geometry_msgs.msg import AccelStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import SetParametersResult
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, PointCloud2

from msg_adapters import (OdometrySample, body_accel_msg, clock_msg, diagonal_covariance, make_imu_msg,
                          odometry_to_msg, profile_to_cloud)
from road_id.errors import UserError
from road_id.nodes.startup import start_node
from road_id.model.iso8608 import class_gd_n0
from road_id.model.simulation import DriveStream
from road_id.model.vehicle import load_vehicle

CHUNK_S = 0.02
PARAMETERS: dict[str, object] = {
    "vehicle_file": "",       # '' = the paper's micro car
    "road_class": "C",
    "gd_n0_m3": 0.0,          # > 0 overrides road_class
    "road_csv": "",           # a measured profile (distance_m,left_m,right_m) instead of a generated road
    "seed": 0,
    "speed_kmh": 80.0,
    "length_m": 0.0,          # 0 = drive until stopped
    "imu_rate_hz": 1000.0,
    "noise": 0.05,            # white noise, fraction of each channel's RMS
    "time_scale": 1.0,        # 1 = real time; > 1 faster than real time
    "publish_clock": False,
    "odom_rate_hz": 50.0,
    "truth_period_s": 0.5,
    "qos_depth": 1000,
    "qos_reliability": "best_effort",  # sensor-data QoS; 'reliable' when every sample must reach a recorder
    "wait_for_subscribers": 0,   # wait (up to wait_timeout_s) until imu/data_raw has this many subscribers
    "wait_timeout_s": 30.0,
    "imu_frame": "imu_link",
    "base_frame": "base_link",
    "odom_frame": "odom",
}


def sensor_qos(depth: int, reliability: str = "best_effort") -> QoSProfile:
    """Sensor-data QoS (best effort, or reliable on request) with a deep history for 1 kHz bursts.

    A reliable publisher also serves best-effort subscribers (RViz, Foxglove), so 'reliable' costs
    compatibility nothing; it makes the middleware resend samples a busy subscriber missed.
    """
    policy = ReliabilityPolicy.RELIABLE if reliability == "reliable" else ReliabilityPolicy.BEST_EFFORT
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=policy)


def validate_parameters(p: dict[str, object]) -> str | None:
    """A reason the parameters are unusable, or None."""
    if not float(p["speed_kmh"]) > 0:
        return "speed_kmh must be > 0"
    if not 1.0 <= float(p["imu_rate_hz"]) <= 10_000.0:
        return "imu_rate_hz must be within 1..10000 Hz"
    if not 0.0 <= float(p["noise"]) < 1.0:
        return "noise is a fraction of each channel's RMS, in [0, 1)"
    if not float(p["time_scale"]) > 0:
        return "time_scale must be > 0 (1 = real time)"
    if float(p["length_m"]) < 0 or float(p["gd_n0_m3"]) < 0:
        return "length_m and gd_n0_m3 must be >= 0"
    if not float(p["odom_rate_hz"]) > 0 or not float(p["truth_period_s"]) > 0:
        return "odom_rate_hz and truth_period_s must be > 0"
    if int(p["qos_depth"]) < 1:
        return "qos_depth must be >= 1"
    if p["qos_reliability"] not in ("best_effort", "reliable"):
        return "qos_reliability must be 'best_effort' or 'reliable'"
    if int(p["wait_for_subscribers"]) < 0 or float(p["wait_timeout_s"]) < 0:
        return "wait_for_subscribers and wait_timeout_s must be >= 0"
    if not p["road_csv"] and not float(p["gd_n0_m3"]):
        try:
            class_gd_n0(str(p["road_class"]))
        except UserError as exc:
            return str(exc)
    return None


class VehicleSimulator(Node):
    """Publishes the simulated drive; :meth:`run` is the deadline loop (call it outside the executor)."""

    def __init__(self, **kwargs) -> None:
        super().__init__("vehicle_simulator", **kwargs)
        for name, default in PARAMETERS.items():
            self.declare_parameter(name, default)
        self.p = {name: self.get_parameter(name).value for name in PARAMETERS}
        reason = validate_parameters(self.p)
        if reason:
            raise UserError(f"vehicle_simulator: {reason}")
        self.add_on_set_parameters_callback(self._refuse_changes)
        self.vehicle = load_vehicle(self.p["vehicle_file"] or None)
        self.stream = self._make_stream()
        qos = sensor_qos(int(self.p["qos_depth"]), str(self.p["qos_reliability"]))
        self.pub_imu = self.create_publisher(Imu, "imu/data_raw", qos)
        self.pub_accel = self.create_publisher(AccelStamped, "body/accel", qos)
        self.pub_odom = self.create_publisher(Odometry, "odom", qos)
        self.pub_truth = self.create_publisher(PointCloud2, "road/truth", qos)
        self.pub_clock = self.create_publisher(Clock, "/clock", 10) if self.p["publish_clock"] else None
        self.published = 0
        self._stop = threading.Event()

    def _refuse_changes(self, params) -> SetParametersResult:
        return SetParametersResult(successful=False, reason="vehicle_simulator parameters are read at start-up; "
                                                            "restart the node to change them")

    def _make_stream(self) -> DriveStream:
        p = self.p
        road = None
        gd = float(p["gd_n0_m3"]) or None
        if p["road_csv"]:
            from road_id.io.profile_csv import read_profile_csv
            from road_id.model.road import profile_from_samples

            table = read_profile_csv(str(p["road_csv"]))
            tracks = table.estimate_tracks()
            left = tracks.get("left", tracks.get("single"))
            road = profile_from_samples(table.distance_m, left, tracks.get("right", left))
        elif gd is None:
            gd = class_gd_n0(str(p["road_class"]))
        length = float(p["length_m"]) or None
        return DriveStream(self.vehicle, float(p["speed_kmh"]) / 3.6, rate_hz=float(p["imu_rate_hz"]),
                           noise=float(p["noise"]), seed=int(p["seed"]), gd_n0_m3=gd, road=road, length_m=length)

    def stop(self) -> None:
        self._stop.set()

    def wait_for_subscribers(self) -> bool:
        """Block until ``imu/data_raw`` has ``wait_for_subscribers`` subscribers (False on timeout)."""
        want = int(self.p["wait_for_subscribers"])
        deadline = time.monotonic() + float(self.p["wait_timeout_s"])
        while want > 0 and self.pub_imu.get_subscription_count() < want:
            if time.monotonic() > deadline or self._stop.wait(0.05):
                self.get_logger().warning(f"only {self.pub_imu.get_subscription_count()} of {want} subscribers "
                                          "after waiting; driving anyway")
                return False
        if want > 0:
            self._stop.wait(0.5)  # let the matched readers finish their handshake on every topic
        return True

    def run(self) -> int:
        """Publish until the drive ends or :meth:`stop`; returns the number of IMU samples published."""
        self.wait_for_subscribers()
        rate = float(self.p["imu_rate_hz"])
        scale = float(self.p["time_scale"])
        odom_every = max(1, int(round(rate / float(self.p["odom_rate_hz"]))))
        truth_every = max(1, int(round(rate * float(self.p["truth_period_s"]))))
        chunk_n = max(1, int(round(CHUNK_S * rate)))
        epoch_ns = self.get_clock().now().nanoseconds
        wall0 = time.monotonic()
        truth_buf: list = []
        k = 0
        half_track = self.vehicle.track_m / 2
        while not self._stop.is_set() and rclpy.ok(context=self.context) and not self.stream.finished:
            chunk = self.stream.next_chunk(chunk_n)
            if len(chunk) == 0:
                break
            for i in range(len(chunk)):
                t = float(chunk.time_s[i])
                delay = wall0 + t / scale - time.monotonic()
                if delay > 0:
                    if self._stop.wait(delay):
                        break
                stamp = epoch_ns + int(round(t * 1e9))
                self._publish_sample(chunk, i, stamp, k, odom_every)
                k += 1
            truth_buf.append(chunk)
            if sum(len(c) for c in truth_buf) >= truth_every:
                self._publish_truth(truth_buf, epoch_ns, half_track)
                truth_buf = []
        if truth_buf and not self._stop.is_set():
            self._publish_truth(truth_buf, epoch_ns, half_track)
        self.published = k
        return k

    def _publish_sample(self, c, i: int, stamp: int, k: int, odom_every: int) -> None:
        if self.pub_clock is not None:
            self.pub_clock.publish(clock_msg(stamp))
        self.pub_imu.publish(make_imu_msg(stamp, c.specific_force[i], c.gyro[i], frame_id=self.p["imu_frame"]))
        self.pub_accel.publish(body_accel_msg(stamp, c.body_acc[i, 0], c.body_acc[i, 1], c.body_acc[i, 2],
                                              frame_id=self.p["base_frame"]))
        if k % odom_every == 0:
            self.pub_odom.publish(odometry_to_msg(OdometrySample(
                stamp_ns=stamp, distance_m=float(c.distance_m[i]), speed_mps=float(c.speed_mps[i]),
                frame_id=self.p["odom_frame"], child_frame_id=self.p["base_frame"])))

    def _publish_truth(self, chunks: list, epoch_ns: int, half_track: float) -> None:
        d = np.concatenate([c.distance_m for c in chunks])
        q = np.vstack([c.q for c in chunks])
        stamp = epoch_ns + int(round(chunks[-1].time_s[-1] * 1e9))
        self.pub_truth.publish(profile_to_cloud(stamp, d, q[:, 0], q[:, 1], half_track,
                                                frame_id=self.p["odom_frame"]))


def _spin_until_shutdown(executor: SingleThreadedExecutor) -> None:
    """Serve parameter services while the deadline loop publishes; ends when the context shuts down."""
    try:
        executor.spin()
    except ExternalShutdownException:
        pass


def main(args: Sequence[str] | None = None) -> int:
    node = start_node(VehicleSimulator, args)
    if node is None:
        return 2
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    spinner = threading.Thread(target=_spin_until_shutdown, args=(executor,), daemon=True)
    spinner.start()
    try:
        n = node.run()
        node.get_logger().info(f"published {n} IMU samples ({node.stream.length_m or 'endless'} m drive)")
    except (KeyboardInterrupt, ExternalShutdownException):
        node.stop()
    finally:
        node.stop()
        rclpy.try_shutdown()  # wakes the executor's wait; then the spin thread ends on its own
        spinner.join(timeout=5.0)
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
