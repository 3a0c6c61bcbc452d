"""Fixtures of the fleet tests: short drives along the default route, real Dask clusters.

Clusters are a ``dask scheduler`` and ``dask worker`` processes on 127.0.0.1 started here (the
workers import this checkout through PYTHONPATH), stopped by their process ids at teardown.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
DASK = str(Path(sys.executable).parent / "dask")


def process_env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    env.update(OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1")
    return env


def simulate(
    out: Path,
    *,
    length_m: float,
    seed: int,
    road_seed: int = 3,
    speed_kmh: float = 80,
    start: list[str] | None = None,
    rate_hz: float = 200,
    imu_rate_hz: float | None = None,
) -> Path:
    from road_id.cli import main

    args = [
        "simulate",
        "--route",
        "default",
        "--road-seed",
        str(road_seed),
        "--seed",
        str(seed),
        *(["--imu-rate-hz", str(imu_rate_hz)] if imu_rate_hz else ["--rate-hz", str(rate_hz)]),
        "--noise",
        "0.03",
        "--length-m",
        str(length_m),
        "--speed-kmh",
        str(speed_kmh),
        "--out",
        str(out),
    ]
    assert main(args + (start or [])) == 0
    return out


@pytest.fixture(scope="session")
def short_drives(tmp_path_factory) -> list[Path]:
    """Five 600 m drives over the start of the default route (same road, other noise)."""
    folder = tmp_path_factory.mktemp("drives")
    return [
        simulate(folder / f"d{i}.csv", length_m=600, seed=10 + i, speed_kmh=70 + 5 * i)
        for i in range(5)
    ]


def write_route_bag(
    bag: Path, vehicle, *, start_m: float, length_m: float, seed: int = 2, road_seed: int = 5
):
    """Write a bag of a drive along the default route.

    Topics: /imu/data_raw, /odom (50 Hz) and /fix (10 Hz).

    Returns the simulated :class:`~road_id.fleet.simulate.RouteDrive`.
    """
    from rclpy.serialization import serialize_message

    from msg_adapters import OdometrySample, make_imu_msg, odometry_to_msg
    from msg_adapters.navsatfix import fix_to_msg
    from road_id.fleet.simulate import route_road, simulate_route_drive
    from road_id.io.bags.writer import BagWriter
    from road_id.io.route import read_route

    t0_ns = 1_765_000_000_000_000_000
    route = read_route("default")
    road = route_road(route, 256e-6, road_seed, vehicle.wheelbase_m)
    run = simulate_route_drive(
        vehicle,
        route,
        road,
        20.0,
        rate_hz=200.0,
        noise=0.03,
        seed=seed,
        start_m=start_m,
        length_m=length_m,
    )
    d = run.drive
    with BagWriter(bag) as writer:
        writer.add_topic("/imu/data_raw", "sensor_msgs/msg/Imu")
        writer.add_topic("/odom", "nav_msgs/msg/Odometry")
        writer.add_topic("/fix", "sensor_msgs/msg/NavSatFix")
        for k in range(len(d)):
            ns = t0_ns + int(round(d.time_s[k] * 1e9))
            writer.write(
                "/imu/data_raw",
                ns,
                serialize_message(make_imu_msg(ns, d.specific_force[k], d.gyro[k])),
            )
            if k % 4 == 0:
                writer.write(
                    "/odom",
                    ns,
                    serialize_message(
                        odometry_to_msg(
                            OdometrySample(ns, float(d.distance_m[k]), float(d.speed_mps[k]))
                        )
                    ),
                )
        for t, lat, lon in zip(run.fix_time_s, run.lat_deg, run.lon_deg):
            ns = t0_ns + int(round(t * 1e9))
            writer.write("/fix", ns, serialize_message(fix_to_msg(ns, lat, lon)))
    return run


def openssl_certificates(folder: Path) -> dict[str, Path]:
    """Make a test CA and one certificate for 127.0.0.1/localhost signed by it (PEM files)."""
    folder.mkdir(parents=True, exist_ok=True)
    ca_key, ca, key, csr, cert = (
        folder / n for n in ("ca.key", "ca.pem", "node.key", "node.csr", "node.pem")
    )
    ext = folder / "san.ext"
    ext.write_text("subjectAltName=DNS:localhost,IP:127.0.0.1\n")
    run = lambda *a: subprocess.run(["openssl", *a], check=True, capture_output=True)  # noqa: E731
    run(
        "req",
        "-x509",
        "-newkey",
        "rsa:2048",
        "-nodes",
        "-keyout",
        str(ca_key),
        "-out",
        str(ca),
        "-days",
        "1",
        "-subj",
        "/CN=road_id test CA",
    )
    run(
        "req",
        "-newkey",
        "rsa:2048",
        "-nodes",
        "-keyout",
        str(key),
        "-out",
        str(csr),
        "-subj",
        "/CN=localhost",
    )
    run(
        "x509",
        "-req",
        "-in",
        str(csr),
        "-CA",
        str(ca),
        "-CAkey",
        str(ca_key),
        "-CAcreateserial",
        "-out",
        str(cert),
        "-days",
        "1",
        "-extfile",
        str(ext),
    )
    return {"ca": ca, "cert": cert, "key": key}


class Cluster:
    """A scheduler and workers as separate processes."""

    def __init__(self, folder: Path, n_workers: int, tls: dict[str, Path] | None = None) -> None:
        folder.mkdir(parents=True, exist_ok=True)
        self.scheduler_file = folder / "scheduler.json"
        tls_args = (
            []
            if tls is None
            else [
                "--protocol",
                "tls",
                "--tls-ca-file",
                str(tls["ca"]),
                "--tls-cert",
                str(tls["cert"]),
                "--tls-key",
                str(tls["key"]),
            ]
        )
        env = process_env()
        log = (folder / "cluster.log").open("w")
        self.processes = [
            subprocess.Popen(
                [
                    DASK,
                    "scheduler",
                    "--host",
                    "127.0.0.1",
                    "--port",
                    "0",
                    "--no-dashboard",
                    "--scheduler-file",
                    str(self.scheduler_file),
                    *tls_args,
                ],
                env=env,
                stdout=log,
                stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL,
            )
        ]
        deadline = time.monotonic() + 60
        while not self.scheduler_file.exists():
            if time.monotonic() > deadline or self.processes[0].poll() is not None:
                self.stop()
                log_text = (folder / "cluster.log").read_text()
                pytest.fail(f"the dask scheduler did not start: {log_text}")
            time.sleep(0.2)
        self.address = json.loads(self.scheduler_file.read_text())["address"]
        for i in range(n_workers):
            self.processes.append(
                subprocess.Popen(
                    [
                        DASK,
                        "worker",
                        "--scheduler-file",
                        str(self.scheduler_file),
                        "--nthreads",
                        "1",
                        "--no-dashboard",
                        "--name",
                        f"w{i}",
                        "--local-directory",
                        str(folder / f"w{i}"),
                        *tls_args,
                    ],
                    env=env,
                    stdout=log,
                    stderr=subprocess.STDOUT,
                    stdin=subprocess.DEVNULL,
                )
            )
        self.wait_for_workers(n_workers, tls)

    def wait_for_workers(self, n: int, tls) -> None:
        from distributed import Client

        from road_id.fleet.cluster import TlsFiles, security

        sec = (
            security(TlsFiles(str(tls["ca"]), str(tls["cert"]), str(tls["key"]))) if tls else None
        )
        with Client(self.address, security=sec, timeout=30, set_as_default=False) as client:
            client.wait_for_workers(n, timeout=120)

    def stop(self) -> None:
        for p in reversed(self.processes):
            if p.poll() is None:
                p.terminate()
        for p in self.processes:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


@pytest.fixture(scope="module")
def dask_cluster(tmp_path_factory):
    """Start a plain-TCP scheduler and two workers on 127.0.0.1."""
    cluster = Cluster(tmp_path_factory.mktemp("cluster"), 2)
    yield cluster
    cluster.stop()


def placement_errors(paths, key_file: Path, route) -> dict:
    """Per drive id: the error (m) of its GPS placement at route distance x, as a function of x.

    For simulated drives that start at route 0 with an exact odometer: a sample GPS placed at
    route distance x was truly at its odometry distance, ``(x - offset) / scale``. The
    placement is the batch's own (:func:`road_id.fleet.placement.place_on_route`), the drive id
    its pseudonym under ``key_file``.
    """
    import numpy as np

    from road_id.fleet.batch import input_digest
    from road_id.fleet.placement import place_on_route
    from road_id.fleet.store import load_key, pseudonym
    from road_id.io.drives import read_drive_csv
    from road_id.series import trapezoid_distance

    key = load_key(key_file)
    out = {}
    for path in paths:
        m = (drive := read_drive_csv(path)).measurements
        odo = trapezoid_distance(m.time_s, m.speed_mps)
        p = place_on_route(drive.fixes, m.time_s, odo, route)
        out[pseudonym(key, "drive", input_digest(path))] = lambda x, p=p: (
            (np.asarray(x, float) - p.offset_m) / p.scale - np.asarray(x, float)
        )
    return out
