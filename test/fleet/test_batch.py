"""road-id batch on real multi-process Dask clusters (plain TCP and TLS), failures and reruns."""

from __future__ import annotations

import signal
import subprocess
import sys
from pathlib import Path

import pytest

from road_id.cli import main
from road_id.fleet.store import SegmentStore
from road_id.io.route import read_route
from test.fleet.conftest import Cluster, openssl_certificates, process_env, write_route_bag

TABLES = (
    "meta",
    "vehicles",
    "drives",
    "segments",
    "profiles",
    "registration",
    "merged",
    "vehicle_gains",
)
BASE = ["--method", "kalman", "--trim-m", "100"]


def _corrupt_inputs(folder: Path) -> tuple[Path, Path]:
    bag = folder / "broken_bag"
    bag.mkdir()
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: [this is not a bag\n")
    (bag / "broken_bag_0.mcap").write_bytes(b"\x89MCAP0\r\n" + b"\x00" * 64)
    csv = folder / "broken.csv"
    csv.write_text("time_s,speed_mps\n0,abc\n")
    return bag, csv


def _tables(db: Path) -> dict[str, list[tuple]]:
    with SegmentStore(db, read_only=True) as store:
        return {t: store.table(t) for t in TABLES}


@pytest.mark.slow
def test_batch_on_a_cluster_reports_corrupt_inputs_and_processes_the_rest(
    dask_cluster, short_drives, micro_car, tmp_path, capsys
):
    bag, csv = _corrupt_inputs(tmp_path)
    good_bag = tmp_path / "good_bag"
    write_route_bag(good_bag, micro_car, start_m=2000.0, length_m=600.0)
    out = tmp_path / "out"
    inputs = [str(p) for p in short_drives[:3]] + [str(bag), str(csv), str(good_bag)]
    assert (
        main(["batch", *inputs, "--scheduler", dask_cluster.address, "--out", str(out), *BASE])
        == 0
    )
    captured = capsys.readouterr()
    assert "4 drives done, 0 skipped (already done), 2 failed" in captured.out
    assert "broken_bag failed:" in captured.err and "broken.csv failed:" in captured.err
    assert "/tmp/road_id_drive_" not in captured.err  # reasons name the input, not the worker
    t = _tables(out / "segments.duckdb")
    status = sorted(r[2] for r in t["drives"])
    assert status == ["done", "done", "done", "done", "failed", "failed"]
    route = read_route("default")
    for row in t["segments"]:
        start, end = row[3], row[4]
        assert end - start == pytest.approx(100.0)
        # Trimmed 100 m at both ends of each drive: the CSVs drove 0-600 m, the bag 2000-2600 m.
        assert (100.0 <= start and end <= 500.0) or (2100.0 <= start and end <= 2500.0)
        lat, lon = row[7], row[8]
        s, off = route.locate(lat, lon)
        assert off[0] < 1e-3 and s[0] == pytest.approx(start, abs=1e-2)  # on the route
    with SegmentStore(out / "segments.duckdb", read_only=True) as store:
        merged = store.merged_rows()
    by_station = {m["station"]: m for m in merged}
    assert set(by_station) <= {1, 2, 3, 21, 22, 23} and {2, 3, 22} <= set(by_station)
    assert by_station[2]["n_passes"] == by_station[3]["n_passes"] == 3  # three passes each
    assert all(0 <= m["repeatability_cv"] < 0.2 for m in merged if m["n_passes"] >= 2)
    assert all(m["repeatability_cv"] is None for m in merged if m["n_passes"] == 1)
    # A rerun skips the three done drives and tries the failed ones again.
    assert (
        main(["batch", *inputs, "--scheduler", dask_cluster.address, "--out", str(out), *BASE])
        == 0
    )
    assert "0 drives done, 4 skipped (already done), 2 failed" in capsys.readouterr().out


@pytest.mark.slow
def test_sigkill_mid_batch_then_rerun_gives_the_uninterrupted_database(
    dask_cluster, short_drives, tmp_path
):
    key = tmp_path / "k.key"
    key.write_text("0123456789abcdef" * 4)
    inputs = [str(p) for p in short_drives]
    common = [*inputs, "--scheduler", dask_cluster.address, *BASE, "--key-file", str(key)]
    assert main(["batch", *common, "--out", str(tmp_path / "whole")]) == 0
    killed = tmp_path / "killed"
    proc = subprocess.Popen(
        [sys.executable, "-m", "road_id.cli", "batch", *common, "--out", str(killed)],
        env=process_env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    for line in proc.stdout:
        if line.startswith("done "):
            proc.send_signal(signal.SIGKILL)
            break
    proc.wait(timeout=60)
    assert proc.returncode == -signal.SIGKILL
    partial = _tables(killed / "segments.duckdb")
    n_done = sum(r[2] == "done" for r in partial["drives"])
    assert 1 <= n_done < len(inputs), "the kill did not land mid-batch"
    assert partial["merged"] == []  # merging had not happened yet
    done_ids = {r[0] for r in partial["drives"] if r[2] == "done"}
    assert {r[0] for r in partial["segments"]} == done_ids  # no drive without its segments
    assert main(["batch", *common, "--out", str(killed)]) == 0
    assert _tables(killed / "segments.duckdb") == _tables(tmp_path / "whole" / "segments.duckdb")


@pytest.mark.slow
def test_tls_cluster_runs_a_batch(short_drives, tmp_path, capsys):
    pem = openssl_certificates(tmp_path / "pki")
    cluster = Cluster(tmp_path / "tls", 1, tls=pem)
    try:
        assert cluster.address.startswith("tls://")
        tls = [
            "--tls-ca-file",
            str(pem["ca"]),
            "--tls-cert",
            str(pem["cert"]),
            "--tls-key",
            str(pem["key"]),
        ]
        out = tmp_path / "out"
        assert (
            main(
                [
                    "batch",
                    str(short_drives[0]),
                    "--scheduler",
                    cluster.address,
                    "--out",
                    str(out),
                    *BASE,
                    *tls,
                ]
            )
            == 0
        )
        assert "1 drives done" in capsys.readouterr().out
        assert (
            main(
                [
                    "batch",
                    str(short_drives[0]),
                    "--scheduler",
                    cluster.address,
                    "--out",
                    str(tmp_path / "o2"),
                    *BASE,
                ]
            )
            == 2
        )
        assert "is a TLS scheduler" in capsys.readouterr().err
    finally:
        cluster.stop()


def test_scheduler_errors_exit_2(short_drives, tmp_path, capsys):
    out = str(tmp_path / "o")
    drive = str(short_drives[0])
    assert main(["batch", drive, "--scheduler", "tcp://192.0.2.10:8786", "--out", out]) == 2
    err = capsys.readouterr().err
    assert "refusing to send drives over plain TCP to 192.0.2.10" in err
    assert (
        main(
            [
                "batch",
                drive,
                "--scheduler",
                "tcp://127.0.0.1:9",
                "--out",
                out,
                "--connect-timeout-s",
                "3",
            ]
        )
        == 2
    )
    assert "cannot reach the Dask scheduler at tcp://127.0.0.1:9" in capsys.readouterr().err
    assert (
        main(
            [
                "batch",
                drive,
                "--scheduler",
                "tcp://127.0.0.1:9",
                "--out",
                out,
                "--tls-ca-file",
                "x",
            ]
        )
        == 2
    )
    assert "TLS needs all of" in capsys.readouterr().err
