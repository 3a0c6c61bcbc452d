"""The road-id command line: outputs, progress-free runs, clear errors (exit 2, no traceback)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import yaml

from road_id.cli import main
from road_id.io.drive_csv import DRIVE_COLUMNS, read_numeric_csv
from road_id.resources import default_vehicle_file


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "road_id.cli", *args], capture_output=True, text=True, timeout=300
    )


def test_simulate_writes_the_documented_columns(tmp_path):
    out = tmp_path / "drive.csv"
    assert (
        main(
            [
                "simulate",
                "--road-class",
                "C",
                "--speed-kmh",
                "60",
                "--length-m",
                "100",
                "--rate-hz",
                "500",
                "--seed",
                "1",
                "--noise",
                "0.05",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    table = read_numeric_csv(out)
    assert tuple(table.columns) == DRIVE_COLUMNS
    t, d, u = table.get("time_s"), table.get("distance_m"), table.get("speed_mps")
    assert d[0] == 0.0 and d[-1] == pytest.approx(100.0, abs=1e-6) and np.allclose(u, 60 / 3.6)
    assert np.allclose(np.diff(t), 1 / 500)
    assert abs(np.mean(table.get("imu_accel_z_mps2")) - 9.80665) < 0.05  # REP 145: +g
    assert abs(np.mean(table.get("accel_z_mps2"))) < 0.05  # z5'' without gravity


def test_simulate_from_a_measured_profile_and_the_multibody_engine(tmp_path):
    x = np.arange(0, 120, 0.1)
    prof = tmp_path / "road.csv"
    np.savetxt(
        prof,
        np.column_stack([x, 0.01 * np.sin(x), 0.01 * np.cos(x)]),
        delimiter=",",
        header="distance_m,left_m,right_m",
        comments="",
    )
    out = tmp_path / "drive.csv"
    assert main(["simulate", "--road-csv", str(prof), "--length-m", "50", "--out", str(out)]) == 0
    t = read_numeric_csv(out)
    left = np.interp(t.get("distance_m") + 2.199, x, 0.01 * np.sin(x))
    np.testing.assert_allclose(t.get("q_fl_m"), left, atol=1e-4)  # the car starts one wheelbase in
    assert (
        main(
            [
                "simulate",
                "--engine",
                "multibody",
                "--length-m",
                "30",
                "--out",
                str(tmp_path / "mb.csv"),
            ]
        )
        == 0
    )


def test_simulate_the_multibody_car_with_tyres_that_leave_the_road(tmp_path, capsys):
    out = tmp_path / "lift.csv"
    args = ["simulate", "--engine", "multibody", "--tyre-model", "lift_off", "--road-class", "E"]
    assert main([*args, "--length-m", "60", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "tyres in the air (FL, FR, RL, RR): " in printed
    shares = [
        float(x.split()[0]) for x in printed.split("tyres in the air")[1].split(":")[1].split(",")
    ]
    assert len(shares) == 4 and max(shares) > 5.0  # class E at 80 km/h: they do leave it
    assert read_numeric_csv(out).get("distance_m")[-1] > 55.0
    assert main(["simulate", "--tyre-model", "lift_off", "--out", str(tmp_path / "x.csv")]) == 2
    assert "--tyre-model lift_off needs --engine multibody" in capsys.readouterr().err


@pytest.mark.parametrize(
    "args, message",
    [
        (
            ["simulate", "--road-class", "Q", "--out", "x.csv"],
            "valid classes: A, B, C, D, E, F, G, H",
        ),
        (
            ["simulate", "--speed-kmh", "-3", "--out", "x.csv"],
            "--speed-kmh must be a finite number > 0",
        ),
        (
            ["simulate", "--speed-kmh", "inf", "--out", "x.csv"],
            "--speed-kmh must be a finite number > 0",
        ),
        (
            ["simulate", "--length-m", "0", "--out", "x.csv"],
            "--length-m must be a finite number > 0",
        ),
        (["simulate", "--length-m", "1e9", "--out", "x.csv"], "too long to simulate at once"),
        (["identify", "missing.csv", "--out", "e.csv"], "cannot read missing.csv"),
        (["identify", "missing.csv", "--dx-m", "0", "--out", "e.csv"], "--dx-m must be > 0"),
        (
            ["identify", "missing.csv", "--route", "nowhere.geojson", "--out", "e.csv"],
            "cannot read route nowhere.geojson",
        ),
        (["train", "--centres", "0", "--out", "m.npz"], "--centres must be at least 1"),
        (["train", "--length-m", "0", "--out", "m.npz"], "--length-m must be a finite number > 0"),
        (["evaluate", "--methods", "magic"], "unknown identifier 'magic'"),
    ],
)
def test_user_errors_exit_2_with_a_message_and_no_traceback(tmp_path, args, message):
    out = subprocess.run(
        [sys.executable, "-m", "road_id.cli", *args],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=120,
    )
    assert out.returncode == 2, out.stderr
    assert message in out.stderr and "Traceback" not in out.stderr


def test_bad_vehicle_file_and_malformed_road_csv_name_the_field_and_line(tmp_path):
    tree = yaml.safe_load(default_vehicle_file().read_text())
    tree["corners"]["front_right"]["damper_ns_per_m"] = "soft"
    car = tmp_path / "car.yaml"
    car.write_text(yaml.safe_dump(tree))
    out = _run("simulate", "--vehicle", str(car), "--out", str(tmp_path / "x.csv"))
    assert out.returncode == 2 and "corners.front_right.damper_ns_per_m" in out.stderr
    road = tmp_path / "road.csv"
    road.write_text("distance_m,left_m,right_m\n0,0,0\n0.1,0.001,oops\n0.2,0,0\n")
    out = _run("simulate", "--road-csv", str(road), "--out", str(tmp_path / "x.csv"))
    assert out.returncode == 2 and "line 3" in out.stderr and "Traceback" not in out.stderr


def test_train_then_identify_a_simulated_drive_and_its_imu_layout(tmp_path, capsys):
    model = tmp_path / "ridge.npz"
    assert (
        main(
            [
                "train",
                "--method",
                "ridge",
                "--speeds-kmh",
                "80",
                "--classes",
                "C",
                "--length-m",
                "500",
                "--out",
                str(model),
            ]
        )
        == 0
    )
    drive = tmp_path / "drive.csv"
    assert (
        main(
            [
                "simulate",
                "--length-m",
                "400",
                "--seed",
                "77",
                "--noise",
                "0.05",
                "--out",
                str(drive),
            ]
        )
        == 0
    )
    est = tmp_path / "est.csv"
    capsys.readouterr()
    assert (
        main(["identify", str(drive), "--model", str(model), "--no-roll", "--out", str(est)]) == 0
    )
    printed = capsys.readouterr().out
    assert "relative RMS error" in printed
    table = read_numeric_csv(est)
    assert {"distance_m", "time_s", "left_m", "right_m", "avg_m", "truth_avg_m"} <= set(
        table.columns
    )
    assert np.all(np.isfinite(table.get("avg_m")))
    err = np.sqrt(
        np.mean((table.get("avg_m") - table.get("truth_avg_m")) ** 2)
        / np.mean(table.get("truth_avg_m") ** 2)
    )
    assert err < 0.15
    # The same drive as an IMU-only CSV (specific force with g and gyro rates).
    full = read_numeric_csv(drive)
    imu = tmp_path / "imu.csv"
    cols = [
        "time_s",
        "speed_mps",
        "imu_accel_z_mps2",
        "gyro_x_radps",
        "gyro_y_radps",
        "q_fl_m",
        "q_fr_m",
    ]
    np.savetxt(
        imu,
        np.column_stack([full.get(c) for c in cols]),
        delimiter=",",
        header=",".join(
            [
                "time_s",
                "speed_mps",
                "accel_z_mps2",
                "gyro_x_radps",
                "gyro_y_radps",
                "q_fl_m",
                "q_fr_m",
            ]
        ),
        comments="",
    )
    assert (
        main(
            [
                "identify",
                str(imu),
                "--model",
                str(model),
                "--no-roll",
                "--out",
                str(tmp_path / "e2.csv"),
            ]
        )
        == 0
    )
    t2 = read_numeric_csv(tmp_path / "e2.csv")
    err2 = np.sqrt(
        np.mean((t2.get("avg_m") - t2.get("truth_avg_m")) ** 2)
        / np.mean(t2.get("truth_avg_m") ** 2)
    )
    assert err2 < 0.2
    # --roll with a model trained without roll is refused, not silently ignored.
    capsys.readouterr()
    assert (
        main(
            [
                "identify",
                str(drive),
                "--model",
                str(model),
                "--roll",
                "--out",
                str(tmp_path / "e3.csv"),
            ]
        )
        == 2
    )
    assert "trained without roll" in capsys.readouterr().err
    assert not (tmp_path / "e3.csv").exists()
    # An output into a folder that does not exist yet is created (checked before the work).
    nested = tmp_path / "new" / "folder" / "est.csv"
    assert main(["identify", str(drive), "--model", str(model), "--out", str(nested)]) == 0
    assert nested.is_file()


def test_a_model_for_another_vehicle_is_refused(tmp_path):
    tree = yaml.safe_load(default_vehicle_file().read_text())
    tree["body"]["mass_kg"] = 1500.0
    car = tmp_path / "heavy.yaml"
    car.write_text(yaml.safe_dump(tree))
    model = tmp_path / "m.npz"
    assert (
        main(
            [
                "train",
                "--vehicle",
                str(car),
                "--method",
                "ridge",
                "--speeds-kmh",
                "80",
                "--classes",
                "C",
                "--length-m",
                "300",
                "--out",
                str(model),
            ]
        )
        == 0
    )
    assert main(["simulate", "--length-m", "200", "--out", str(tmp_path / "d.csv")]) == 0
    out = _run(
        "identify",
        str(tmp_path / "d.csv"),
        "--model",
        str(model),
        "--out",
        str(tmp_path / "e.csv"),
    )
    assert out.returncode == 2 and "trained for vehicle" in out.stderr
