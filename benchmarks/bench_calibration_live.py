"""Live calibration through the real node over DDS (``python -m benchmarks calibration_live``).

Issue 9 "Live", measured on the node itself: a held-out 4 km drive of a car unlike its YAML
(``road_id.evaluation.online_calibration``'s cases and seeds: the ``mix`` car, mass +13 %,
dampers 80 %, tyres 90 %, and the +22 % payload car; class C, 3 % noise, a 1 kHz IMU
0.6 / 0.3 / 0.25 m off the centroid) is written to a bag (``/imu/data_raw``, ``/odom`` at
50 Hz) and played by ``road-id play`` (its own process) into a ``road_identifier`` with
``calibrate:=true`` and the book YAML (the IMU pose in it), run in this process on an
``EventsExecutor`` with its worker thread as the executable runs it, beside a listener of
``road/profile`` and ``/diagnostics``; all on an isolated ROS graph (a ROS_DOMAIN_ID of its
own, localhost discovery). Played faster than real time (``ROAD_ID_LIVE_RATE``, default 2);
the node's backlog (newest stamp received minus newest identified) is sampled and printed, so
a node that did not keep up shows. Then ``road-id identify BAG --calibrate`` on the same bag
(:func:`road_id.cli.calibrate.calibrated_vehicle` and :func:`road_id.cli.inputs.identify_file`,
what the command runs).

Printed per case, from what the listener received:

- the calibration status's ``window_m`` (road the fit used) when it first said ``converged``,
  and the handover distance of the first switch (``car_in_use``: "since H m");
- the fit on up to 3 km (the last fit with ``window_m`` <= 3000 m): each scale with its 95 %
  interval against the truth, and the bounce/pitch response error
  (:func:`road_id.calibration.compare.response_error`) of that car, of the car in use then, of
  the offline fit and of the book car, against the true car;
- the axle-average relative RMS error (0.5-30 m band) over 3-4 km, live against offline, on
  the same stretch;
- the live grid: strictly increasing, its largest and smallest step (the drive has no gaps:
  every step should be the 0.1 m grid, within the float32 ``x`` of the cloud) and the steps
  around each handover;
- the node's counts (received vs published, dropped, errors) and the status levels seen.

Settings: ``ROAD_ID_LIVE_METHOD`` (default: the registry's default), ``ROAD_ID_LIVE_CASES``
(indices into ``online_calibration.CASES``, default ``2,0``: ``mix``, then the payload),
``ROAD_ID_LIVE_LENGTH_M`` (default 4000, the drives of ``online_calibration``). The node
publishes a point once it has the smoother's latency of road beyond it, and its last stretch
when it stops (all but the band-pass margin, 90 m); the error is over 3 km to the live
profile's end.
Several minutes per case; opt-in (``benchmarks/__main__.py``).
"""

from __future__ import annotations

import dataclasses
import os
import re
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from road_id.calibration.compare import response_error
from road_id.calibration.parameters import scaled_vehicle
from road_id.evaluation import online_calibration as oc
from road_id.evaluation.scoring import score_estimate
from road_id.identification import registry
from road_id.identification.profile import ProfileEstimate
from road_id.model.simulation import Drive
from road_id.model.vehicle import default_vehicle_file, load_vehicle

T0_NS = 1_700_000_000_000_000_000
ODOM_HZ = 50.0
QOS_DEPTH = 20_000
STATUS = "road_identifier: calibration"
MAIN_STATUS = "road_id: road_identifier"
FIT_AT_M = 3000.0


def _isolated_graph() -> None:
    """Use a ROS domain of this run's own (above the tests' 1-100) and localhost discovery."""
    os.environ["ROS_DOMAIN_ID"] = str(101 + os.getpid() % 100)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"


def posed_book_yaml(folder: Path) -> Path:
    """Write the book YAML with the cases' IMU position (0.6 / 0.3 / 0.25 m off the centroid)."""
    text = default_vehicle_file().read_text()
    old = "  position_m: [0.0, 0.0, 0.0]"
    if text.count(old) != 1:
        raise RuntimeError(f"the book YAML has no single {old.strip()!r} line to replace")
    path = folder / "book_imu_off_centroid.yaml"
    path.write_text(text.replace(old, f"  position_m: {list(oc.LEVER_ARM_M)}"))
    return path


def write_bag(drive: Drive, path: Path) -> int:
    """Write the drive as ``/imu/data_raw`` (every sample) and ``/odom`` (50 Hz); return n IMU."""
    from rclpy.serialization import serialize_message

    from msg_adapters import OdometrySample, make_imu_msg, odometry_to_msg
    from road_id.io.bags import BagWriter

    next_odom = 0.0
    with BagWriter(path) as writer:
        writer.add_topic("/imu/data_raw", "sensor_msgs/msg/Imu")
        writer.add_topic("/odom", "nav_msgs/msg/Odometry")
        for i in range(len(drive)):
            t = float(drive.time_s[i])
            stamp = T0_NS + int(round(t * 1e9))
            if t >= next_odom:
                odo = OdometrySample(
                    stamp_ns=stamp,
                    distance_m=float(drive.distance_m[i]),
                    speed_mps=float(drive.speed_mps[i]),
                )
                writer.write("/odom", stamp, serialize_message(odometry_to_msg(odo)))
                next_odom += 1.0 / ODOM_HZ
            msg = make_imu_msg(stamp, drive.specific_force[i], drive.gyro[i])
            writer.write("/imu/data_raw", stamp, serialize_message(msg))
    return len(drive)


def run_live(bag: Path, n_imu: int, yaml_path: Path, method: str, rate: float) -> dict:
    """Play the bag into the node with ``calibrate:=true``; return what the listener got."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.experimental import EventsExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import PointCloud2

    from msg_adapters import cloud_to_profile, diagnostic_statuses
    from road_id.nodes.road_identifier import RoadIdentifier

    params = {
        "vehicle_file": str(yaml_path),
        "method": method,
        "calibrate": True,
        "input": "imu",
        "input_rate_hz": 1000.0,
        "qos_reliability": "reliable",
        "qos_depth": QOS_DEPTH,
        "diagnostics_period_s": 0.5,
    }
    clouds, diags, backlog = [], [], []
    rclpy.init()
    try:
        node = RoadIdentifier(
            parameter_overrides=[Parameter(k, value=v) for k, v in params.items()]
        )
        listener = Node("calibration_live_listener")
        listener.create_subscription(
            PointCloud2, "road/profile", lambda m: clouds.append(cloud_to_profile(m)), 1000
        )
        listener.create_subscription(
            DiagnosticArray,
            "/diagnostics",
            lambda m: diags.append({s.name: s for s in diagnostic_statuses(m)}),
            100,
        )
        executor = EventsExecutor()
        for n in (node, listener):
            executor.add_node(n)
        stop = threading.Event()

        def spin() -> None:
            while not stop.is_set():
                executor.spin_once(timeout_sec=0.1)

        node.start_worker()  # as the executable: identification off the callbacks
        spinner = threading.Thread(target=spin, daemon=True)
        spinner.start()
        start = time.monotonic()
        play = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "road_id.cli",
                "play",
                str(bag),
                "--rate",
                f"{rate:g}",
                "--wait-for-subscribers",
                "1",
                "--delay",
                "0.5",
                "--qos-depth",
                str(QOS_DEPTH),
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )

        def sample_backlog() -> None:
            if node.newest_input_t is not None and node.identified_t is not None:
                backlog.append(node.newest_input_t - node.identified_t)

        while play.poll() is None:
            sample_backlog()
            time.sleep(0.5)
        play_out = play.stdout.read()
        if play.returncode != 0:
            raise RuntimeError(f"road-id play failed ({play.returncode}): {play_out}")
        deadline = time.monotonic() + 600.0
        while time.monotonic() < deadline:  # the worker identifies what is queued
            sample_backlog()
            done = node.counts["received"] >= n_imu and node.identified_t is not None
            if done and node.newest_input_t - node.identified_t < 0.05:  # the last batch
                break
            time.sleep(0.5)
        node.stop_worker(timeout_s=120.0)
        wall_s = time.monotonic() - start
        time.sleep(2.0)  # the listener takes the last clouds and a last diagnostics
        stop.set()
        spinner.join(5.0)
        executor.shutdown(timeout_sec=1.0)
        counts = dict(node.counts)
        handovers = list(node.identifier.stream.handovers_m)
        node.destroy_node()
        listener.destroy_node()
    finally:
        rclpy.try_shutdown()
    return {
        "clouds": clouds,
        "diags": diags,
        "counts": counts,
        "backlog_s": np.array(backlog or [0.0]),
        "wall_s": wall_s,
        "handovers_m": handovers,
        "player": play_out.strip().splitlines()[-1:] if play_out.strip() else [],
    }


def _scales(values: dict, prefix: str = "") -> dict[str, tuple[float, float, float]]:
    """``{name: (scale, low, high)}`` from a calibration status (``prefix`` ``in_use_``: car)."""
    out = {}
    for key, value in values.items():
        match = re.fullmatch(rf"{prefix}(\w+?)_scale", key)
        if match and (prefix or not key.startswith("in_use_")):
            name = match.group(1)
            low = float(values.get(f"{name}_low_95", "nan")) if not prefix else float("nan")
            high = float(values.get(f"{name}_high_95", "nan")) if not prefix else float("nan")
            out[name] = (float(value), low, high)
    return out


def calibration_timeline(diags: list[dict]) -> dict:
    """First convergence, first switch, the fit on up to 3 km, and the levels seen."""
    statuses = [d[STATUS] for d in diags if STATUS in d]
    first_converged = next(
        (float(s.values["window_m"]) for s in statuses if s.values["state"] == "converged"), None
    )
    first_switch = next((s for s in statuses if "since" in s.values["car_in_use"]), None)
    switch_m = None
    if first_switch is not None:
        switch_m = float(re.search(r"since (\d+) m", first_switch.values["car_in_use"]).group(1))
    fits = [s for s in statuses if "mass_scale" in s.values]
    at_3km = [s for s in fits if float(s.values["window_m"]) <= FIT_AT_M]
    levels: list[tuple[str, str, float]] = []
    for s in statuses:
        key = (s.level, s.values["state"])
        if not levels or levels[-1][:2] != key:
            levels.append((*key, float(s.values["window_m"])))
    # OK only when converged, never over a fault or while collecting.
    ok_wrong = sum(1 for s in statuses if s.level == "OK" and s.values["state"] != "converged")
    return {
        "first_converged_m": first_converged,
        "first_switch_m": switch_m,
        "fit_3km": at_3km[-1] if at_3km else None,
        "last": statuses[-1] if statuses else None,
        "levels": levels,
        "ok_not_converged": ok_wrong,
        "n_statuses": len(statuses),
    }


def live_estimate(clouds: list) -> ProfileEstimate:
    """Return the live profile as one estimate (distances from the clouds' float32 x)."""
    d = np.concatenate([c.distance_m for c in clouds]).astype(float)
    left = np.concatenate([c.left_m for c in clouds])
    right = np.concatenate([c.right_m for c in clouds])
    zero = np.zeros_like(d)
    return ProfileEstimate(
        d, zero, left, right, (left + right) / 2, zero, zero, zero, "live", False
    )


def grid_check(d: np.ndarray, handovers_m: list[float]) -> str:
    """Strictly increasing, the step range, holes/repeats, the steps around each handover."""
    steps = np.diff(d)
    text = (
        f"{d.size} points {d[0]:.1f}-{d[-1]:.1f} m, strictly increasing: "
        f"{bool(np.all(steps > 0))}, steps {steps.min():.4f}-{steps.max():.4f} m, "
        f"holes (> 0.15 m) {int(np.sum(steps > 0.15))}, repeats (<= 0.05 m) "
        f"{int(np.sum(steps <= 0.05))}"
    )
    for h in handovers_m:
        near = (d[1:] > h - 1.0) & (d[:-1] < h + 1.0)
        if near.any():
            s = steps[near]
            text += f"; at the handover {h:.1f} m steps {s.min():.4f}-{s.max():.4f} m"
        else:
            text += f"; nothing published around the handover {h:.1f} m"
    return text


def _error(est: ProfileEstimate, drive: Drive, band: tuple, lo: float, hi: float) -> float:
    part = est.subset((est.distance_m > lo) & (est.distance_m <= hi))
    score = score_estimate(part, drive.distance_m, drive.q[:, :2], band)["avg"]
    return float(score.relative_rms_error)


def run_case(index: int, method: str, rate: float, folder: Path, length_m: float) -> None:
    """Drive, play, listen, identify offline; print the case's figures."""
    from road_id.cli.calibrate import calibrated_vehicle
    from road_id.cli.inputs import identify_file

    label, scales, kmh, gd = oc.CASES[index]
    yaml_path = posed_book_yaml(folder)
    book = load_vehicle(yaml_path)
    truth = scaled_vehicle(book, scales)
    drive = oc.held_out_drive(truth, kmh, gd, oc.SEED_BASE + index, length_m=length_m)
    bag = folder / f"case{index}"
    start = time.perf_counter()
    n_imu = write_bag(drive, bag)
    drive_s = float(drive.time_s[-1])
    print(
        f"-- {label}: {kmh:g} km/h, {drive.distance_m[-1]:.0f} m, {drive_s:.0f} s, seed "
        f"{oc.SEED_BASE + index}; bag written in {time.perf_counter() - start:.0f} s"
    )
    live = run_live(bag, n_imu, yaml_path, method, rate)
    c = live["counts"]
    print(
        f"   live: {live['wall_s']:.0f} s wall for {drive_s:.0f} s of drive (played x{rate:g}); "
        f"backlog max {live['backlog_s'].max():.1f} s, median {np.median(live['backlog_s']):.1f}"
        f" s; received {c['received']} of {n_imu}, dropped {c['dropped']}, out of order "
        f"{c['out_of_order']}, errors {c['errors']}, resets {c['resets']}; "
        f"{len(live['clouds'])} clouds, player: {' '.join(live['player'])}"
    )
    tl = calibration_timeline(live["diags"])
    print(
        f"   first converged on {tl['first_converged_m']} m of road; first switch: handover at "
        f"{tl['first_switch_m']} m; handovers {[round(h, 1) for h in live['handovers_m']]}; "
        f"{tl['n_statuses']} statuses, OK while not converged: {tl['ok_not_converged']}"
    )
    print("   levels: " + ", ".join(f"{lv} {st} (from {w:.0f} m)" for lv, st, w in tl["levels"]))
    fitted = calibrated_vehicle(str(bag), book, False)  # road-id identify --calibrate
    offline = identify_file(bag, fitted, method=method)
    off = offline.estimate
    off = dataclasses.replace(off, distance_m=off.distance_m + offline.distance_offset_m)
    fit = tl["fit_3km"]
    if fit is not None:
        got = _scales(fit.values)
        inside = all(lo <= scales.get(k, 1.0) <= hi for k, (_, lo, hi) in got.items())
        fit_car = scaled_vehicle(book, {k: v for k, (v, _, _) in got.items()})
        in_use_scales = _scales(fit.values, "in_use_")
        in_use = scaled_vehicle(book, {k: v for k, (v, _, _) in in_use_scales.items()})
        print(
            f"   fit on {fit.values['window_m']} m ({fit.values['state']}): "
            + ", ".join(
                f"{k} {v:.3f} [{lo:.3f}, {hi:.3f}] (true {scales.get(k, 1.0):.2f})"
                for k, (v, lo, hi) in got.items()
            )
            + f"; truth inside every interval: {inside}"
        )
        print(
            f"   response off the true car: book {response_error(book, truth):.3f}, live fit "
            f"{response_error(fit_car, truth):.3f}, car in use then "
            f"{response_error(in_use, truth):.3f} ({fit.values['car_in_use']}), offline fit "
            f"{response_error(fitted, truth):.3f}"
        )
    est = live_estimate(live["clouds"])
    print(f"   live grid: {grid_check(est.distance_m, live['handovers_m'])}")
    hi = min(4000.0, float(est.distance_m[-1]))
    live_err = _error(est, drive, offline.band_m, FIT_AT_M, hi)
    off_err = _error(off, drive, offline.band_m, FIT_AT_M, hi)
    print(
        f"   error {FIT_AT_M:.0f}-{hi:.0f} m: live {live_err:.4f}, offline (identify "
        f"--calibrate) {off_err:.4f}, live - offline {live_err - off_err:+.4f}",
        flush=True,
    )


def main() -> None:
    """Run the cases named by ``ROAD_ID_LIVE_CASES`` and print their figures."""
    _isolated_graph()
    method = os.environ.get("ROAD_ID_LIVE_METHOD", registry.DEFAULT)
    rate = float(os.environ.get("ROAD_ID_LIVE_RATE", "2"))
    cases = [int(k) for k in os.environ.get("ROAD_ID_LIVE_CASES", "2,0").split(",")]
    length_m = float(os.environ.get("ROAD_ID_LIVE_LENGTH_M", "4000"))
    print(
        f"road_identifier calibrate:=true over DDS, {method}, IMU at {oc.LEVER_ARM_M} m, 1 kHz, "
        f"class C, 3 % noise, book YAML given"
    )
    with tempfile.TemporaryDirectory(prefix="road_id_calibration_live_") as tmp:
        for index in cases:
            run_case(index, method, rate, Path(tmp), length_m)
