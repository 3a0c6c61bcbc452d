"""``vehicle_simulator`` node: the 7-DOF car driving an ISO 8608 road, published like a vehicle.

Thin wrapper over :class:`road_id.model.simulation.DriveStream`: parameters in, messages out.

Publishes (sensor-data QoS: best effort, keep-last ``qos_depth``):

================ ============================= ========= ======================================
topic            type                          frame     content
================ ============================= ========= ======================================
``imu/data_raw`` sensor_msgs/Imu               imu_link  specific force with +g, gyro (REP 145)
``body/accel``   geometry_msgs/AccelStamped    base_link linear.z = z5'', angular.x/y = z6''/z7''
``odom``         nav_msgs/Odometry             odom      pose x = distance, twist x = speed
``road/truth``   sensor_msgs/PointCloud2       odom      true front-track profile just driven
``fix``          sensor_msgs/NavSatFix         gps       GPS along ``route`` (only when set)
``/clock``       rosgraph_msgs/Clock                     simulated time (``publish_clock``)
``/diagnostics`` diagnostic_msgs/DiagnosticArray         real-time pace; WARN when behind
================ ============================= ========= ======================================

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
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import AccelStamped
from nav_msgs.msg import Odometry
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, NavSatFix, PointCloud2

from msg_adapters import (
    OdometrySample,
    StatusSpec,
    body_accel_msg,
    clock_msg,
    diagnostic_array,
    diagonal_covariance,
    make_imu_msg,
    odometry_to_msg,
    profile_to_cloud,
)
from road_id.errors import UserError
from road_id.io.route import read_route
from road_id.model.iso8608 import class_gd_n0
from road_id.model.simulation import DriveStream
from road_id.model.vehicle import load_vehicle
from road_id.nodes.common.health import simulator_status
from road_id.nodes.common.parameters import ParamSpec, declare_all, live_parameters
from road_id.nodes.simulator_gps import (
    GPS_SPECS,
    FixPlan,
    check_gps,
    route_length_m,
    route_track,
)
from road_id.nodes.startup import StopRequest, run_node

CHUNK_S = 0.02
#: Variance published for what the simulation knows exactly (0 would mean "unknown" to consumers).
EXACT_VARIANCE = 1e-12
#: Variance of what the messages do not carry (pose z, roll, pitch; twist z, roll and pitch rates).
UNMODELLED_VARIANCE = 1e6

SPECS: dict[str, ParamSpec] = {
    "vehicle_file": ParamSpec("", "vehicle YAML; '' = the paper's micro car"),
    "road_class": ParamSpec("C", "ISO 8608 road class A-H (geometric-mean Gd(n0))"),
    "gd_n0_m3": ParamSpec(0.0, "road roughness Gd(n0), m^3; > 0 overrides road_class", low=0.0),
    "road_csv": ParamSpec(
        "",
        "a measured profile CSV (distance_m and elevation_m, left_m/right_m or "
        "avg_m) instead of a generated road",
    ),
    "seed": ParamSpec(0, "random seed of the road and the sensor noise", low=0),
    "speed_kmh": ParamSpec(
        80.0, "constant forward speed, km/h", low=0.0, low_open=True, high=500.0
    ),
    "length_m": ParamSpec(0.0, "drive length, m; 0 = drive until stopped", low=0.0, high=1e7),
    "imu_rate_hz": ParamSpec(1000.0, "IMU sample rate, Hz", low=1.0, high=10_000.0),
    "noise": ParamSpec(
        0.05,
        "white sensor noise, fraction of each channel's RMS",
        low=0.0,
        high=1.0,
        high_open=True,
    ),
    "time_scale": ParamSpec(
        1.0,
        "simulated seconds per wall second (1 = real time)",
        low=0.0,
        low_open=True,
        high=1000.0,
        live=True,
    ),
    "publish_clock": ParamSpec(False, "publish /clock for use_sim_time consumers"),
    "odom_rate_hz": ParamSpec(50.0, "odometry rate, Hz", low=0.0, low_open=True, high=10_000.0),
    "truth_period_s": ParamSpec(0.5, "period of road/truth clouds, s", low=0.0, low_open=True),
    "qos_depth": ParamSpec(1000, "history depth of the sensor topics", low=1, high=1_000_000),
    "qos_reliability": ParamSpec(
        "best_effort",
        "sensor topics' QoS; 'reliable' when every sample must reach a recorder",
        choices=("best_effort", "reliable"),
    ),
    "wait_for_subscribers": ParamSpec(
        0,
        "wait (up to wait_timeout_s) until imu/data_raw has this many subscribers",
        low=0,
        high=1000,
    ),
    "wait_timeout_s": ParamSpec(30.0, "longest wait for subscribers, s", low=0.0),
    "diagnostics_period_s": ParamSpec(
        1.0, "period of /diagnostics, s", low=0.0, low_open=True, high=3600.0, live=True
    ),
    "lag_warn_s": ParamSpec(
        0.25,
        "WARN when publishing falls this far behind schedule, s",
        low=0.0,
        low_open=True,
        live=True,
    ),
    "imu_frame": ParamSpec("imu_link", "frame_id of imu/data_raw"),
    "base_frame": ParamSpec("base_link", "frame_id of body/accel, child frame of odom"),
    "odom_frame": ParamSpec("odom", "frame_id of odom and road/truth"),
    **GPS_SPECS,
}


def sensor_qos(depth: int, reliability: str = "best_effort") -> QoSProfile:
    """Sensor-data QoS (best effort, or reliable on request) with a deep history for 1 kHz bursts.

    A reliable publisher also serves best-effort subscribers (RViz, Foxglove), so 'reliable' costs
    compatibility nothing; it makes the middleware resend samples a busy subscriber missed.
    """
    policy = (
        ReliabilityPolicy.RELIABLE if reliability == "reliable" else ReliabilityPolicy.BEST_EFFORT
    )
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=policy)


def validate_parameters(p: dict[str, object]) -> str | None:
    """Return a reason the combination of (individually valid) parameters is unusable, or None."""
    if not p["road_csv"] and not float(p["gd_n0_m3"]):
        try:
            class_gd_n0(str(p["road_class"]))
        except UserError as exc:
            return str(exc)
    return check_gps(p)


class VehicleSimulator(Node):
    """Publishes the simulated drive; :meth:`run` is the deadline loop (outside the executor)."""

    def __init__(self, **kwargs) -> None:
        super().__init__("vehicle_simulator", **kwargs)
        self.p = declare_all(self, SPECS)
        reason = validate_parameters(self.p)
        if reason:
            raise UserError(f"vehicle_simulator: {reason}")
        live_parameters(self, SPECS, self.p, self._apply)
        self.vehicle = load_vehicle(self.p["vehicle_file"] or None)
        try:
            self.route = read_route(str(self.p["route"])) if self.p["route"] else None
        except UserError as exc:
            raise UserError(f"vehicle_simulator: parameter route: {exc}") from None
        self.stream = self._make_stream()
        self.fix_plan = (
            FixPlan(self.p, self.route, self.stream.speed_mps, self.stream.length_m)
            if self.route is not None
            else None
        )
        self._covariances = self._sensor_covariances()
        qos = sensor_qos(int(self.p["qos_depth"]), str(self.p["qos_reliability"]))
        self.pub_imu = self.create_publisher(Imu, "imu/data_raw", qos)
        self.pub_accel = self.create_publisher(AccelStamped, "body/accel", qos)
        self.pub_odom = self.create_publisher(Odometry, "odom", qos)
        self.pub_truth = self.create_publisher(PointCloud2, "road/truth", qos)
        self.pub_fix = self.create_publisher(NavSatFix, "fix", qos) if self.fix_plan else None
        self.pub_clock = (
            self.create_publisher(Clock, "/clock", 10) if self.p["publish_clock"] else None
        )
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.published = 0
        self.status: tuple[str, str] = ("OK", "starting")
        self._stop = threading.Event()
        self._rescale = threading.Event()  # time_scale changed: re-anchor the schedule

    def _apply(self, names) -> None:
        if "time_scale" in names:
            self._rescale.set()

    def _make_stream(self) -> DriveStream:
        p = self.p
        road = None
        gd = float(p["gd_n0_m3"]) or None
        want = float(p["length_m"])
        if self.route is not None:
            want = route_length_m(self.route, want)
        if p["road_csv"]:
            from road_id.io.road_csv import read_road_csv

            road = read_road_csv(str(p["road_csv"]))
            available = road.end_m - road.x0_m - self.vehicle.wheelbase_m
            if want > available + 1e-9 or available <= 0:
                raise UserError(
                    f"vehicle_simulator: {p['road_csv']} holds {available:.1f} m after the "
                    f"first wheelbase; length_m (or the route) asks for {want:.1f} m"
                )
            length = want or available
        else:
            if gd is None:
                gd = class_gd_n0(str(p["road_class"]))
            length = want or None
            if int(p["road_seed"]) >= 0:
                road = route_track(self.route, gd, int(p["road_seed"]), self.vehicle.wheelbase_m)
        if self.vehicle.imu_lowpass_hz is not None:
            raise UserError(
                "vehicle_simulator: the vehicle YAML gives the IMU a low-pass (imu.lowpass_hz), "
                "which the live simulator does not simulate; remove it for this node"
            )
        return DriveStream(
            self.vehicle,
            float(p["speed_kmh"]) / 3.6,
            rate_hz=float(p["imu_rate_hz"]),
            noise=float(p["noise"]),
            seed=int(p["seed"]),
            gd_n0_m3=gd,
            road=road,
            length_m=length,
        )

    def _sensor_covariances(self) -> dict[str, np.ndarray]:
        """Row-major covariances of the published channels, from the simulator's noise levels."""
        std = self.stream.noise_std

        def var3(name: str, cols: slice) -> np.ndarray:
            return np.maximum(std[name][cols] ** 2, EXACT_VARIANCE)

        pose = np.array(
            [
                EXACT_VARIANCE,
                EXACT_VARIANCE,
                UNMODELLED_VARIANCE,
                UNMODELLED_VARIANCE,
                UNMODELLED_VARIANCE,
                EXACT_VARIANCE,
            ]
        )  # x, y, z, roll, pitch, yaw
        return {
            "accel": diagonal_covariance(var3("specific_force", slice(0, 3))),
            "gyro": diagonal_covariance(var3("gyro", slice(0, 3))),
            "pose": np.diag(pose).reshape(36),
            "twist": np.diag(pose).reshape(36),
        }

    def stop(self) -> None:
        """Ask the publishing loop and any wait to end."""
        self._stop.set()

    def wait_for_subscribers(self) -> bool:
        """Wait until ``imu/data_raw`` has ``wait_for_subscribers`` subscribers; False: timeout."""
        want = int(self.p["wait_for_subscribers"])
        deadline = time.monotonic() + float(self.p["wait_timeout_s"])
        while want > 0 and self.pub_imu.get_subscription_count() < want:
            if self._stop.is_set():
                return False
            if time.monotonic() > deadline or self._stop.wait(0.05):
                self.get_logger().warning(
                    f"only {self.pub_imu.get_subscription_count()} of {want} subscribers "
                    "after waiting; driving anyway"
                )
                return False
        if want > 0:
            self._stop.wait(0.5)  # let the matched readers finish their handshake on every topic
        return True

    def run(self) -> int:
        """Publish until the drive ends or :meth:`stop`; returns the IMU samples published."""
        self.wait_for_subscribers()
        rate = float(self.p["imu_rate_hz"])
        odom_every = max(1, int(round(rate / float(self.p["odom_rate_hz"]))))
        truth_every = max(1, int(round(rate * float(self.p["truth_period_s"]))))
        chunk_n = max(1, int(round(CHUNK_S * rate)))
        epoch_ns = self.get_clock().now().nanoseconds
        pace = _Pace(float(self.p["time_scale"]))
        truth_buf: list = []
        k = 0
        t = 0.0
        half_track = self.vehicle.track_m / 2
        next_diag = time.monotonic() + float(self.p["diagnostics_period_s"])
        while not self._stop.is_set() and not self.stream.finished:
            chunk = self.stream.next_chunk(chunk_n)
            if len(chunk) == 0:
                break
            for i in range(len(chunk)):
                t = float(chunk.time_s[i])
                if self._rescale.is_set():
                    self._rescale.clear()
                    pace.rescale(float(self.p["time_scale"]), t)
                delay = pace.due(t) - time.monotonic()
                if delay > 0 and self._stop.wait(delay):
                    break
                stamp = epoch_ns + int(round(t * 1e9))
                self._publish_sample(chunk, i, stamp, k, odom_every)
                if self.fix_plan is not None:
                    for msg in self.fix_plan.due(t, epoch_ns):
                        self.pub_fix.publish(msg)
                k += 1
            if self._stop.is_set():
                break
            truth_buf.append(chunk)
            if sum(len(c) for c in truth_buf) >= truth_every:
                self._publish_truth(truth_buf, epoch_ns, half_track)
                truth_buf = []
            now = time.monotonic()
            if now >= next_diag:
                self._publish_diagnostics(pace, t, k, now)
                next_diag = now + float(self.p["diagnostics_period_s"])
        if truth_buf and not self._stop.is_set():
            self._publish_truth(truth_buf, epoch_ns, half_track)
        self.published = k
        if not self._stop.is_set():
            self._publish_diagnostics(pace, t, k, time.monotonic(), finished=True)
        return k

    def _publish_sample(self, c, i: int, stamp: int, k: int, odom_every: int) -> None:
        cov = self._covariances
        if self.pub_clock is not None:
            self.pub_clock.publish(clock_msg(stamp))
        self.pub_imu.publish(
            make_imu_msg(
                stamp,
                c.specific_force[i],
                c.gyro[i],
                frame_id=self.p["imu_frame"],
                linear_acceleration_covariance=cov["accel"],
                angular_velocity_covariance=cov["gyro"],
            )
        )
        self.pub_accel.publish(
            body_accel_msg(
                stamp,
                c.body_acc[i, 0],
                c.body_acc[i, 1],
                c.body_acc[i, 2],
                frame_id=self.p["base_frame"],
            )
        )
        if k % odom_every == 0:
            msg = odometry_to_msg(
                OdometrySample(
                    stamp_ns=stamp,
                    distance_m=float(c.distance_m[i]),
                    speed_mps=float(c.speed_mps[i]),
                    frame_id=self.p["odom_frame"],
                    child_frame_id=self.p["base_frame"],
                )
            )
            msg.pose.covariance = cov["pose"]
            msg.twist.covariance = cov["twist"]
            self.pub_odom.publish(msg)

    def _publish_truth(self, chunks: list, epoch_ns: int, half_track: float) -> None:
        d = np.concatenate([c.distance_m for c in chunks])
        q = np.vstack([c.q for c in chunks])
        stamp = epoch_ns + int(round(chunks[-1].time_s[-1] * 1e9))
        self.pub_truth.publish(
            profile_to_cloud(stamp, d, q[:, 0], q[:, 1], half_track, frame_id=self.p["odom_frame"])
        )

    def _publish_diagnostics(
        self, pace: "_Pace", t: float, k: int, now: float, finished: bool = False
    ) -> None:
        factor, lag = pace.report(t, now)
        if finished:
            factor = t / max(now - pace.start, 1e-9)
        level, message = simulator_status(
            factor, pace.scale, lag, float(self.p["lag_warn_s"]), finished
        )
        if level != "OK" and self.status[0] == "OK":
            self.get_logger().warning(message)
        self.status = (level, message)
        values = {
            "published": k,
            "simulated_s": t,
            "real_time_factor": factor,
            "time_scale": pace.scale,
            "lag_s": lag,
            "imu_rate_hz": float(self.p["imu_rate_hz"]),
            "subscribers": self.pub_imu.get_subscription_count(),
        }
        if self.fix_plan is not None:
            values["fixes_published"] = self.fix_plan.published
        self.pub_diag.publish(
            diagnostic_array(
                self.get_clock().now().nanoseconds,
                [
                    StatusSpec(
                        name="road_id: vehicle_simulator",
                        hardware_id="road_id",
                        level=level,
                        message=message,
                        values=values,
                    )
                ],
            )
        )


class _Pace:
    """The deadline schedule: simulated time ``t`` is due at wall ``anchor + (t - t0) / scale``."""

    def __init__(self, scale: float) -> None:
        self.scale = scale
        self._anchor, self._t0 = time.monotonic(), 0.0
        self.start = self._anchor
        self._last = (self._anchor, 0.0)  # (wall, simulated) at the previous report

    def rescale(self, scale: float, t: float) -> None:
        """Keep the current lag, continue at the new scale from simulated time ``t``."""
        self._anchor, self._t0 = self.due(t), t
        self.scale = scale

    def due(self, t: float) -> float:
        return self._anchor + (t - self._t0) / self.scale

    def report(self, t: float, now: float) -> tuple[float, float]:
        """(achieved simulated s per wall s since the previous report, seconds behind schedule)."""
        wall0, t_prev = self._last
        self._last = (now, t)
        return (t - t_prev) / max(now - wall0, 1e-9), max(0.0, now - self.due(t))


def _spin(node: VehicleSimulator, stop: StopRequest) -> None:
    """Serve parameter services in a thread while the deadline loop publishes in this one."""
    stop.on_stop(node.stop)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    done = threading.Event()

    def serve() -> None:
        while not done.is_set():
            executor.spin_once(timeout_sec=0.1)

    spinner = threading.Thread(target=serve, name="vehicle_simulator-executor", daemon=True)
    spinner.start()
    try:
        n = node.run()
        how = f"stopped by {stop.signal_name}" if stop.is_set() else "drive finished"
        node.get_logger().info(
            f"published {n} IMU samples ({node.stream.length_m or 'endless'} m drive, {how})"
        )
    finally:
        done.set()
        spinner.join(timeout=5.0)
        executor.shutdown(timeout_sec=1.0)


def main(args: Sequence[str] | None = None) -> int:
    """Run the vehicle simulator node; return the process exit code."""
    return run_node(VehicleSimulator, args, _spin)


if __name__ == "__main__":
    raise SystemExit(main())
