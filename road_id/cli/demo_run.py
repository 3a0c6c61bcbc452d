"""``road-id demo``: the whole pipeline, three ROS 2 processes, on the default car and road.

1. the default identifier model is trained if it is not cached yet (progress shown);
2. ``bag_recorder`` and ``road_identifier`` start as separate processes;
3. ``vehicle_simulator`` drives the micro car over a class C road at 80 km/h (faster than real
   time), waiting for its subscribers first so nothing is lost;
4. the bag is closed and read back: the live profile is scored against the recorded truth,
   ``road-id identify`` on the bag is compared with the live node, and a report (PNG plots, IRI
   per segment, HTML) is written next to the bag. A drive that fits on the packaged route
   follows it with GPS, and the live segment ends are checked against it (demo_position).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
import warnings
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from road_id.cli.common import training_bar
from road_id.cli.demo_position import demo_route, position_figures
from road_id.cli.inputs import identify_file
from road_id.errors import UserError
from road_id.evaluation.metrics import score
from road_id.identification import registry
from road_id.identification.defaults import default_model, default_model_path
from road_id.identification.training import TrainingSpec
from road_id.io.bag_drive import PROFILE_TOPIC, TRUTH_TOPIC, read_profile_topic, truth_on_grid
from road_id.io.bags import bag_info
from road_id.model.vehicle import load_vehicle
from road_id.report import write_report
from road_id.roughness import RoughnessWarning, segment_roughness

NODE_START_TIMEOUT_S = 60.0


@dataclass(frozen=True)
class DemoConfig:
    """Settings of one demo run: the drive, the identifier, pacing and output.

    The drive: ``length_m`` (m) at ``speed_kmh`` (km/h) on an ISO 8608 ``road_class`` road from
    ``seed``; ``noise`` is the sensor noise std as a fraction of each channel's RMS.
    ``time_scale`` is simulated time per wall time. The bag is written to ``bags_dir / name``
    (``name`` empty: ``demo_<UTC time>``), its logs and report next to it.
    """

    length_m: float = 2000.0
    speed_kmh: float = 80.0
    road_class: str = "C"
    seed: int = 2026
    noise: float = 0.05
    time_scale: float = 2.0
    method: str = registry.DEFAULT
    bags_dir: Path = Path("bags")
    name: str = ""
    compression: str = "none"  # the recorder's MCAP chunk compression: none or zstd


def _node(module: str, params: dict[str, object], log: Path) -> subprocess.Popen:
    args = [sys.executable, "-m", f"road_id.nodes.{module}", "--ros-args"]
    for key, value in params.items():
        if isinstance(value, bool):
            value = "true" if value else "false"
        elif isinstance(value, (list, tuple)):
            value = "[" + ",".join(f"'{v}'" for v in value) + "]"
        args += ["-p", f"{key}:={value}"]
    handle = log.open("w")
    return subprocess.Popen(args, stdout=handle, stderr=subprocess.STDOUT, env=os.environ.copy())


def _stop(proc: subprocess.Popen, timeout: float = 20.0) -> int:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            return proc.wait(timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            return proc.wait()
    return proc.returncode


def run_demo(cfg: DemoConfig = DemoConfig(), say=print) -> dict:
    """Run the demo; returns the figures it printed."""
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    vehicle = load_vehicle()
    started = time.monotonic()
    # The identifier node reads the simulator's 1 kHz IMU: the default model for that input is
    # trained here, before any node starts (the simulator waits only so long for subscribers).
    imu = {"source": "imu", "input_rate_hz": 1000.0}
    if (
        registry.entry(cfg.method).learned
        and not default_model_path(vehicle, cfg.method, False, **imu).is_file()
    ):
        say(f"training the default {cfg.method} model (first use; cached afterwards) ...")
        spec = TrainingSpec.for_method(cfg.method, source="imu", input_rate_hz=1000.0)
        with training_bar(spec) as progress:
            default_model(vehicle, cfg.method, False, progress=progress, **imu)
    name = cfg.name or "demo_" + datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%SZ")
    bag = cfg.bags_dir / name
    if bag.exists():
        raise UserError(f"{bag} exists already; choose another --name")
    logs = cfg.bags_dir / f"{name}_logs"
    logs.mkdir(parents=True, exist_ok=True)
    route = demo_route(cfg.length_m)
    say(f"starting bag_recorder and road_identifier (logs in {logs}) ...")
    recorder = _node(
        "bag_recorder",
        {"output": str(bag), "compression": cfg.compression},
        logs / "bag_recorder.log",
    )
    identifier = _node(
        "road_identifier",
        {
            "method": cfg.method,
            "input": "imu",
            "qos_reliability": "reliable",
            "qos_depth": 5000,
            **({"route": route} if route else {}),
        },
        logs / "road_identifier.log",
    )
    simulator = None
    try:
        duration = cfg.length_m / (cfg.speed_kmh / 3.6)
        say(
            f"driving {cfg.length_m:g} m of class {cfg.road_class} at {cfg.speed_kmh:g} km/h "
            f"({duration:.0f} s of driving at {cfg.time_scale:g}x real time) ..."
        )
        simulator = _node(
            "vehicle_simulator",
            {
                "length_m": cfg.length_m,
                "speed_kmh": cfg.speed_kmh,
                "road_class": cfg.road_class,
                "seed": cfg.seed,
                "noise": cfg.noise,
                "time_scale": cfg.time_scale,
                "wait_for_subscribers": 2,
                "qos_reliability": "reliable",
                "qos_depth": 5000,
                "wait_timeout_s": NODE_START_TIMEOUT_S,
                **({"route": route} if route else {}),
            },
            logs / "vehicle_simulator.log",
        )
        rc = simulator.wait(timeout=NODE_START_TIMEOUT_S + 4 * duration / cfg.time_scale + 60)
        if rc != 0:
            raise UserError(
                f"vehicle_simulator exited with {rc}; see {logs / 'vehicle_simulator.log'}"
            )
        time.sleep(3.0)  # the identifier publishes the last stretches; the recorder writes them
    finally:
        for proc in (identifier, recorder) + ((simulator,) if simulator else ()):
            _stop(proc)
    if not (bag / "metadata.yaml").is_file():
        raise UserError(f"the recorder left no bag at {bag}; see {logs / 'bag_recorder.log'}")
    figures = analyse(bag, vehicle, cfg, say)
    figures["wall_time_s"] = time.monotonic() - started
    say(f"done in {figures['wall_time_s']:.0f} s")
    return figures


def analyse(bag: Path, vehicle, cfg: DemoConfig, say=print) -> dict:
    """Score the live profile against the recorded truth and against offline identification.

    Prints the figures through ``say``, writes the report next to the bag and returns the figures.
    """
    info = bag_info(bag)
    counts = {t.name: t.message_count for t in info.topics}
    say(f"bag {bag}: " + ", ".join(f"{k} {v}" for k, v in sorted(counts.items())))
    live = read_profile_topic(bag, PROFILE_TOPIC)
    truth = read_profile_topic(bag, TRUTH_TOPIC)
    if live is None or truth is None:
        raise UserError(f"{bag} lacks {PROFILE_TOPIC} or {TRUTH_TOPIC}; see the node logs")
    grid, tracks, band = truth_on_grid(truth)
    truth_avg = np.interp(live.distance_m, grid, band.mean(axis=1))
    live_avg = 0.5 * (live.left_m + live.right_m)
    inner = (live.distance_m > live.distance_m[0] + 30) & (
        live.distance_m < live.distance_m[-1] - 30
    )
    s_live = score(live_avg[inner], truth_avg[inner])
    offline = identify_file(bag, vehicle, method=cfg.method, use_roll=False)
    off_d = offline.estimate.distance_m + offline.distance_offset_m
    off_avg = np.interp(live.distance_m, off_d, offline.estimate.avg_m)
    both = inner & (live.distance_m >= off_d[0]) & (live.distance_m <= off_d[-1])
    diff = float(
        np.sqrt(np.mean((off_avg[both] - live_avg[both]) ** 2))
        / np.sqrt(np.mean(live_avg[both] ** 2))
    )
    # IRI per 100 m: the half-car index (average track), live estimate against the true profile.
    # (A trailing stretch shorter than half a segment is not reported; that is expected here.)
    warnings.filterwarnings(
        "ignore", message="the last .* are shorter than half", category=RoughnessWarning
    )
    seg_grid = np.arange(live.distance_m[0], live.distance_m[-1], 0.05)
    est_seg = segment_roughness(
        seg_grid,
        {"single": np.interp(seg_grid, live.distance_m, live_avg)},
        band_wavelength_m=(1.0, 20.0),  # inside the estimate's pass band
    )
    true_seg = segment_roughness(
        seg_grid,
        {
            "left": np.interp(seg_grid, grid, tracks[:, 0]),
            "right": np.interp(seg_grid, grid, tracks[:, 1]),
        },
    )
    true_hri = [s.iri_m_per_km for s in true_seg if s.track == "hri"]
    est_hri = [s.iri_m_per_km for s in est_seg]
    n = min(len(true_hri), len(est_hri))
    rel = np.abs(np.array(est_hri[:n]) - np.array(true_hri[:n])) / np.array(true_hri[:n])
    imu_count = counts.get("/imu/data_raw", 0)
    lines = [
        "",
        f"road_id demo: {cfg.method} on the micro car, class {cfg.road_class}, "
        f"{cfg.speed_kmh:g} km/h, {100 * cfg.noise:g} % noise, "
        f"{live.distance_m[-1] - live.distance_m[0]:.0f} m identified live",
        "| figure | value |",
        "|---|---|",
        f"| IMU messages recorded | {imu_count} |",
        f"| profile messages recorded | {counts.get(PROFILE_TOPIC, 0)} |",
        "| live profile vs truth, axle average 0.5-30 m: relative RMS error | "
        f"{s_live.relative_rms_error:.3f} |",
        f"| live profile vs truth: correlation | {s_live.correlation:.3f} |",
        f"| offline 'road-id identify BAG' vs live: relative RMS difference | {diff:.2e} |",
        "| HRI per 100 m within 10 % of the true HRI | "
        f"{int(np.sum(rel <= 0.10))} of {n} segments |",
        f"| HRI per 100 m: median / max relative error | {np.median(rel):.3f} / {rel.max():.3f} |"
        if n
        else "",
    ]
    figures: dict = {}
    if "/fix" in counts:
        rows, figures = position_figures(bag)
        lines += rows
    say("\n".join(line for line in lines if line))
    report_dir = bag.parent / f"{bag.name}_report"
    # The cloud carries float32 distances; lay them on an exact uniform grid for the report.
    uniform = np.arange(live.distance_m[0], live.distance_m[-1], 0.1)
    write_report(
        report_dir,
        uniform,
        {"avg": np.interp(uniform, live.distance_m, live_avg)},
        {"avg": np.interp(uniform, live.distance_m, truth_avg)},
        est_seg,
        title=f"road_id demo: {bag.name}",
        meta={
            "method": cfg.method,
            "vehicle": vehicle.name,
            "speed_kmh": cfg.speed_kmh,
            "road_class": cfg.road_class,
            "noise": cfg.noise,
            "bag": str(bag),
        },
        truth_segments=[s for s in true_seg if s.track == "hri"],
    )
    say(f"report: {report_dir / 'index.html'} (plots: {report_dir})")
    return {
        **figures,
        "relative_rms_error": s_live.relative_rms_error,
        "correlation": s_live.correlation,
        "offline_vs_live": diff,
        "hri_within_10pct": float(np.mean(rel <= 0.10)) if n else None,
        "imu_messages": imu_count,
        "report": str(report_dir),
    }
