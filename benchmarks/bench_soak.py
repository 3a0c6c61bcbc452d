"""Soak: the three-process pipeline at 1 kHz for 10 minutes (``python -m benchmarks soak``).

``vehicle_simulator`` (1 kHz IMU, real time) -> ``road_identifier`` -> ``bag_recorder`` run as
separate processes on an isolated ROS graph (a ROS_DOMAIN_ID of its own, localhost discovery).
While the car drives, each process's resident set size (RSS) is sampled once a second; afterwards
the bag is read back for:

- messages published vs recorded per topic (the simulator's and the identifier's own counts,
  from their last ``/diagnostics``), i.e. nothing lost;
- RSS per process, first minute vs last minute of the drive; the baseline is each process's own
  first-minute RSS measured in the same run (growth in MB and as a ratio of it);
- the identifier's output latency over time: for every ``/road/profile`` message, the recorder's
  receive time minus the receive time of the IMU message it was computed up to (wall seconds,
  one clock), first minute vs last minute (ratio last/first); and its callback p99 from
  ``/diagnostics``, first vs last minute;
- a timeline, minute by minute: latency, callback p99, each RSS and the machine's load average
  (other jobs on a shared machine show there, not as a trend of the pipeline).

The duration is ``ROAD_ID_SOAK_S`` seconds of driving (default 600). The machine it runs on is
loaded for that long: two of the three processes are busy at 1 kHz.
"""

from __future__ import annotations

import os
import signal
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from road_id.identification import registry

DEFAULT_DURATION_S = 600.0
SPEED_KMH = 80.0
NODE_START_TIMEOUT_S = 60.0
SAMPLE_PERIOD_S = 1.0
WINDOW_S = 60.0  # "first minute" / "last minute"
IMU_TOPIC, PROFILE_TOPIC, DIAG_TOPIC = "/imu/data_raw", "/road/profile", "/diagnostics"
NODES = ("vehicle_simulator", "road_identifier", "bag_recorder")


def rss_bytes(pid: int) -> int | None:
    """Return the resident set size of ``pid`` in bytes (psutil, else /proc); None if gone."""
    try:
        import psutil
    except ImportError:
        try:
            for line in Path(f"/proc/{pid}/status").read_text().splitlines():
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) * 1024  # the kernel writes kB
        except OSError:
            pass
        return None
    try:
        return int(psutil.Process(pid).memory_info().rss)
    except psutil.Error:
        return None


def _node(module: str, params: dict[str, object], log: Path) -> subprocess.Popen:
    args = [sys.executable, "-m", f"road_id.nodes.{module}", "--ros-args"]
    for key, value in params.items():
        args += ["-p", f"{key}:={value}"]
    return subprocess.Popen(args, stdout=log.open("w"), stderr=subprocess.STDOUT)


def _stop(proc: subprocess.Popen, timeout_s: float = 30.0) -> int:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            return proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            return proc.wait()
    return proc.returncode


def _isolated_graph() -> None:
    """Use a ROS domain of this run's own (above the tests' 1-100) and localhost discovery."""
    os.environ["ROS_DOMAIN_ID"] = str(101 + os.getpid() % 100)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"


def run_pipeline(duration_s: float, workdir: Path) -> dict:
    """Drive ``duration_s`` s through the three processes; return RSS samples, bag and logs."""
    from road_id.identification.defaults import default_model
    from road_id.model.vehicle import load_vehicle

    _isolated_graph()
    # The identifier's model for a 1 kHz IMU, trained now if not cached (the simulator waits
    # only so long for its subscribers).
    default_model(load_vehicle(), "grnn", False, source="imu", input_rate_hz=1000.0)
    bag, logs = workdir / "soak", workdir / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    procs = {
        "bag_recorder": _node("bag_recorder", {"output": str(bag)}, logs / "bag_recorder.log"),
        "road_identifier": _node(
            "road_identifier",
            {
                "method": registry.DEFAULT,
                "input": "imu",
                "qos_reliability": "reliable",
                "qos_depth": 5000,
            },
            logs / "road_identifier.log",
        ),
    }
    procs["vehicle_simulator"] = _node(
        "vehicle_simulator",
        {
            "length_m": duration_s * SPEED_KMH / 3.6,
            "speed_kmh": SPEED_KMH,
            "road_class": "C",
            "seed": 2026,
            "time_scale": 1.0,
            "imu_rate_hz": 1000.0,
            "wait_for_subscribers": 2,
            "qos_reliability": "reliable",
            "qos_depth": 5000,
            "wait_timeout_s": NODE_START_TIMEOUT_S,
        },
        logs / "vehicle_simulator.log",
    )
    samples: list[tuple[float, dict[str, int | None], float]] = []  # (s, RSS B, load average)
    start = time.monotonic()
    sim = procs["vehicle_simulator"]
    try:
        deadline = start + NODE_START_TIMEOUT_S + 2.0 * duration_s + 60.0
        while sim.poll() is None and time.monotonic() < deadline:
            rss = {n: rss_bytes(p.pid) for n, p in procs.items()}
            samples.append((time.monotonic() - start, rss, os.getloadavg()[0]))
            time.sleep(SAMPLE_PERIOD_S)
        if sim.poll() is None:
            raise RuntimeError(f"the simulator did not finish; see {logs}")
        time.sleep(3.0)  # the identifier publishes its last stretches, the recorder writes them
    finally:
        codes = {n: _stop(p) for n, p in reversed(list(procs.items()))}
    return {"samples": samples, "bag": bag, "logs": logs, "exit_codes": codes}


def _header_stamp_ns(raw: bytes) -> int:
    """``header.stamp`` of a little-endian CDR message whose first field is a std_msgs/Header."""
    sec, nanosec = struct.unpack_from("<iI", raw, 4)
    return sec * 1_000_000_000 + nanosec


def read_back(bag: Path) -> dict:
    """Per-topic counts, IMU and profile stamps/receive times, and the nodes' diagnostics."""
    from msg_adapters import diagnostic_values
    from road_id.io.bags import bag_info, read_messages
    from road_id.io.bags.reader import deserialize

    counts = {t.name: t.message_count for t in bag_info(bag).topics}
    imu_stamp, imu_recv, prof_stamp, prof_recv, diags = [], [], [], [], []
    for topic, msgtype, log_ns, raw in read_messages(
        bag, topics=[IMU_TOPIC, PROFILE_TOPIC, DIAG_TOPIC]
    ):
        if topic == IMU_TOPIC:
            imu_stamp.append(_header_stamp_ns(raw))
            imu_recv.append(log_ns)
        elif topic == PROFILE_TOPIC:
            prof_stamp.append(_header_stamp_ns(raw))
            prof_recv.append(log_ns)
        else:
            diags.append((log_ns, diagnostic_values(deserialize(raw, msgtype))))
    return {
        "counts": counts,
        "imu": (np.array(imu_stamp), np.array(imu_recv)),
        "profile": (np.array(prof_stamp), np.array(prof_recv)),
        "diagnostics": diags,
    }


def output_latency_s(imu: tuple, profile: tuple) -> tuple[np.ndarray, np.ndarray]:
    """(receive time s, latency s) per profile message, both on the recorder's clock.

    The latency is the profile's receive time minus the receive time of the IMU message whose
    stamp the profile carries (the newest input it was computed from).
    """
    imu_stamp, imu_recv = imu
    prof_stamp, prof_recv = profile
    order = np.argsort(imu_stamp)
    stamps, recv = imu_stamp[order], imu_recv[order]
    idx = np.clip(np.searchsorted(stamps, prof_stamp), 1, len(stamps) - 1)
    nearer_left = (prof_stamp - stamps[idx - 1]) < (stamps[idx] - prof_stamp)
    idx = np.where(nearer_left, idx - 1, idx)
    ok = np.abs(stamps[idx] - prof_stamp) < 500_000  # within half a 1 kHz period
    return prof_recv[ok] * 1e-9, (prof_recv[ok] - recv[idx[ok]]) * 1e-9


def _first_last(t: np.ndarray, v: np.ndarray, t0: float, t1: float) -> tuple[np.ndarray, ...]:
    return v[(t >= t0) & (t < t0 + WINDOW_S)], v[(t > t1 - WINDOW_S) & (t <= t1)]


def summarise(run: dict, data: dict) -> dict:
    """Return the soak figures: counts published/recorded, RSS and latency first/last minute."""
    last: dict[str, dict] = {}
    callback: list[tuple[float, float]] = []
    for log_ns, status in data["diagnostics"]:
        for name, values in status.items():
            node = name.split(": ", 1)[-1]
            last[node] = values
            if node == "road_identifier" and "callback_p99_ms" in values:
                callback.append((log_ns * 1e-9, float(values["callback_p99_ms"])))
    sim, ident = last.get("vehicle_simulator", {}), last.get("road_identifier", {})
    counts = data["counts"]
    imu_published = int(float(sim.get("published", -1)))
    lost = {
        "/imu/data_raw": imu_published - counts.get(IMU_TOPIC, 0),
        "/body/accel": imu_published - counts.get("/body/accel", 0),
        "identifier input": imu_published - int(float(ident.get("received", -1))),
        "/road/profile": int(float(ident.get("published", -1))) - counts.get(PROFILE_TOPIC, 0),
    }
    recv_t, latency = output_latency_s(data["imu"], data["profile"])
    imu_recv = data["imu"][1] * 1e-9
    t0, t1 = float(imu_recv.min()), float(imu_recv.max())  # the drive, on the recorder's clock
    lat_first, lat_last = _first_last(recv_t, latency, t0, t1)
    cb = np.array(callback) if callback else np.zeros((0, 2))
    cb_first, cb_last = _first_last(cb[:, 0], cb[:, 1], t0, t1)
    # RSS: the drive spans the samples during which the simulator was publishing.
    times = np.array([s[0] for s in run["samples"]])
    drive_len = t1 - t0
    drive_end = times[-1]
    rss = {}
    for node in NODES:
        values = np.array(
            [np.nan if s[1][node] is None else s[1][node] / 2**20 for s in run["samples"]]
        )
        first, last_min = _first_last(times, values, drive_end - drive_len, drive_end)
        rss[node] = (float(np.nanmedian(first)), float(np.nanmedian(last_min)))
    timeline = []  # per minute of the drive: latency p50/p99, callback p99, RSS, load
    load = np.array([s[2] for s in run["samples"]])
    rss_all = {
        node: np.array(
            [np.nan if s[1][node] is None else s[1][node] / 2**20 for s in run["samples"]]
        )
        for node in NODES
    }
    for k in range(int(np.ceil(drive_len / WINDOW_S - 0.01))):  # not a last sliver of a minute
        a, b = t0 + k * WINDOW_S, min(t0 + (k + 1) * WINDOW_S, t1)
        lat = latency[(recv_t >= a) & (recv_t < b)]
        cbk = cb[(cb[:, 0] >= a) & (cb[:, 0] < b), 1]
        sa = drive_end - drive_len + k * WINDOW_S
        here = (times >= sa) & (times < sa + WINDOW_S)
        timeline.append(
            (
                k,
                float(np.median(lat)) if lat.size else np.nan,
                float(np.percentile(lat, 99)) if lat.size else np.nan,
                float(np.median(cbk)) if cbk.size else np.nan,
                {
                    n: float(np.nanmedian(v[here])) if here.any() else np.nan
                    for n, v in rss_all.items()
                },
                float(np.median(load[here])) if here.any() else np.nan,
            )
        )
    return {
        "timeline": timeline,
        "duration_s": drive_len,
        "imu_published": imu_published,
        "counts": counts,
        "lost": lost,
        "profile_published": int(float(ident.get("published", -1))),
        "rss_mb": rss,
        "latency_s": (lat_first, lat_last),
        "callback_p99_ms": (cb_first, cb_last),
        "real_time_factor": float(sim.get("real_time_factor", np.nan)),
        "exit_codes": run["exit_codes"],
    }


def report(f: dict) -> None:
    """Print the figures of :func:`summarise`."""
    c = f["counts"]
    print(
        f"   {f['duration_s']:.0f} s at 1 kHz: simulator published {f['imu_published']} IMU "
        f"samples (real-time factor {f['real_time_factor']:.3f}); recorded {IMU_TOPIC} "
        f"{c.get(IMU_TOPIC, 0)}, /body/accel {c.get('/body/accel', 0)}, /odom "
        f"{c.get('/odom', 0)}, {PROFILE_TOPIC} {c.get(PROFILE_TOPIC, 0)} of "
        f"{f['profile_published']} published"
    )
    print("   lost: " + ", ".join(f"{k} {v}" for k, v in f["lost"].items()))
    print(f"   exit codes: {f['exit_codes']}")
    print("   RSS MB        first min   last min   growth   growth / first-minute RSS")
    for node, (first, last) in f["rss_mb"].items():
        print(
            f"   {node:17s} {first:8.1f}  {last:9.1f}  {last - first:+7.1f}   "
            f"{(last - first) / first:+.3f}"
        )
    (lf, ll), (cf, cl) = f["latency_s"], f["callback_p99_ms"]
    print(
        f"   output latency s  first min p50 {np.median(lf):.3f} p99 {np.percentile(lf, 99):.3f}"
        f" | last min p50 {np.median(ll):.3f} p99 {np.percentile(ll, 99):.3f}"
        f" | ratio p50 last/first {np.median(ll) / np.median(lf):.3f}"
        f"   ({len(lf)} / {len(ll)} profile messages)"
    )
    if len(cf) and len(cl):
        print(
            f"   identifier callback p99 ms: first min {np.median(cf):.3f}, last min "
            f"{np.median(cl):.3f} (ratio {np.median(cl) / np.median(cf):.3f})"
        )
    print("   minute  latency p50 s  p99 s  callback p99 ms  RSS MB sim / ident / rec  load avg")
    for k, p50, p99, cbk, rss, load in f["timeline"]:
        mb = " / ".join(f"{rss[n]:.1f}" for n in NODES)
        print(f"   {k:6d}  {p50:13.3f}  {p99:5.3f}  {cbk:15.3f}  {mb:>24s}  {load:8.2f}")


def main() -> None:
    """Run the soak for ``ROAD_ID_SOAK_S`` s (default 600) and print its figures."""
    duration = float(os.environ.get("ROAD_ID_SOAK_S", DEFAULT_DURATION_S))
    with tempfile.TemporaryDirectory(prefix="road_id_soak_") as tmp:
        run = run_pipeline(duration, Path(tmp))
        if not (run["bag"] / "metadata.yaml").is_file():
            raise RuntimeError(f"the recorder left no bag; exit codes {run['exit_codes']}")
        report(summarise(run, read_back(run["bag"])))
