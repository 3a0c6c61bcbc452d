"""Identification from real-IMU streams: odd rates, jitter, drops, an IMU away from the centroid.

Held-out drives (seeds from ``HELDOUT_SEED_BASE``), the micro car, the IMU layout (specific force
and gyro rates at the IMU's pose, 3-5 % noise), the default method scored on the axle average in
the 0.5-30 m band against band-limited truth. The default models are the ones a user gets on first
use: trained for the vehicle and its IMU pose on simulated IMU signals at the input's rate class.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from road_id.cli import main
from road_id.evaluation.evaluate import _segment_agreement, check_held_out
from road_id.evaluation.scoring import score_estimate
from road_id.identification.dataset import front_axle_distance
from road_id.identification.defaults import default_model, default_model_path
from road_id.identification.identify import build_identifier, identify_measurements
from road_id.identification.learned import LearnedIdentifier
from road_id.identification.training import HELDOUT_SEED_BASE, TrainingSpec, train
from road_id.model.iso8608 import class_gd_n0
from road_id.model.road import make_profile
from road_id.model.simulation import simulate_drive
from road_id.signals import from_drive

LEVER_ARM_M = (0.6, 0.3, 0.25)


@pytest.fixture(scope="session")
def offset_car(micro_car):
    return dataclasses.replace(micro_car, imu_position_m=LEVER_ARM_M)


@pytest.fixture(scope="session")
def imu_model_100hz(micro_car):
    """Return the first-use default model for a 100 Hz IMU at the centroid."""
    return default_model(micro_car, "grnn", False, source="imu", input_rate_hz=100.0)


@pytest.fixture(scope="session")
def imu_model_400hz_offset(offset_car):
    """Return the first-use default model for a ~400 Hz IMU 0.6 / 0.3 / 0.25 m off centre."""
    return default_model(offset_car, "grnn", False, source="imu", input_rate_hz=397.3)


def _drive(
    vehicle,
    seed: int,
    kmh: float,
    cls: str,
    rate: float,
    noise: float,
    jitter: float = 0.0,
    drop: float = 0.0,
    length: float = 1000.0,
):
    u = kmh / 3.6
    margin = vehicle.wheelbase_m + 5.0
    road = make_profile(class_gd_n0(cls), length + 2 * margin, seed=seed, x0_m=-margin)
    return simulate_drive(
        vehicle,
        road,
        u,
        duration_s=length / u,
        rate_hz=rate,
        noise=noise,
        seed=seed,
        start_m=0.0,
        jitter_s=jitter,
        drop_fraction=drop,
    )


def _score(model, drive, seed: int) -> tuple[float, float]:
    check_held_out(model, [seed])
    m = from_drive(drive, source="imu", use_roll=False)
    est = LearnedIdentifier(model).estimate(m)
    dist = front_axle_distance(drive.time_s, drive.speed_mps)
    avg = score_estimate(est, dist, drive.q[:, :2], model.spec.band_m)["avg"]
    hri, _, n = _segment_agreement(est, dist, drive.q[:, :2], False)
    assert n >= 8
    return avg.relative_rms_error, hri


@pytest.mark.slow
@pytest.mark.filterwarnings("ignore::UserWarning")
@pytest.mark.parametrize("k, noise", [(0, 0.03), (1, 0.05)])
def test_default_grnn_on_a_100_hz_imu_at_50_kmh_class_d(micro_car, imu_model_100hz, k, noise):
    seed = HELDOUT_SEED_BASE + 81_000 + k
    err, hri = _score(imu_model_100hz, _drive(micro_car, seed, 50.0, "D", 100.0, noise), seed)
    assert err <= 0.06, err
    assert hri >= 0.9, hri


@pytest.mark.slow
@pytest.mark.filterwarnings("ignore::UserWarning")
@pytest.mark.parametrize("k, noise", [(0, 0.03), (1, 0.05)])
def test_default_grnn_on_a_jittered_lossy_400_hz_imu_off_the_centroid(
    offset_car, imu_model_400hz_offset, k, noise
):
    seed = HELDOUT_SEED_BASE + 82_000 + k
    drive = _drive(offset_car, seed, 70.0, "C", 397.3, noise, jitter=2e-4, drop=0.01)
    assert (
        0.005 < 1.0 - len(drive) / (drive.time_s[-1] * 397.3) < 0.02
    )  # about 1 % of the samples missing
    err, hri = _score(imu_model_400hz_offset, drive, seed)
    assert err <= 0.06, err
    assert hri >= 0.9, hri


@pytest.mark.slow
def test_the_imu_pose_is_what_makes_the_offset_imu_work(
    micro_car, offset_car, imu_model_400hz_offset
):
    """The same stream through a model for an IMU at the centroid: the pose is not a detail."""
    seed = HELDOUT_SEED_BASE + 83_000
    drive = _drive(offset_car, seed, 70.0, "C", 397.3, 0.04, jitter=2e-4, drop=0.01)
    err, _ = _score(imu_model_400hz_offset, drive, seed)
    m_ignoring_pose = from_drive(
        dataclasses.replace(drive, imu_pose=micro_car.imu_pose), source="imu", use_roll=False
    )
    est = LearnedIdentifier(imu_model_400hz_offset).estimate(m_ignoring_pose)
    dist = front_axle_distance(drive.time_s, drive.speed_mps)
    wrong = score_estimate(est, dist, drive.q[:, :2], (0.5, 30.0))["avg"].relative_rms_error
    assert err <= 0.06 and wrong > 2 * err, (err, wrong)


@pytest.mark.slow
def test_first_use_trains_and_caches_a_model_for_the_moved_imu(
    micro_car, offset_car, imu_model_400hz_offset
):
    path = default_model_path(offset_car, "grnn", False, source="imu", input_rate_hz=397.3)
    assert path.is_file()
    assert path != default_model_path(micro_car, "grnn", False, source="imu", input_rate_hz=397.3)
    assert imu_model_400hz_offset.vehicle_digest == offset_car.digest() != micro_car.digest()
    assert (
        imu_model_400hz_offset.spec.source == "imu"
        and imu_model_400hz_offset.spec.input_rate_hz == 400.0
    )
    # The lookup finds it again (no training: a progress callback would hear of it).
    heard: list[str] = []
    again = default_model(
        offset_car, "grnn", False, progress=heard.append, source="imu", input_rate_hz=400.0
    )
    assert not heard and again.seeds == imu_model_400hz_offset.seeds


@pytest.fixture(scope="module")
def small_imu_ridge(micro_car):
    return train(
        micro_car,
        TrainingSpec(
            method="ridge",
            speeds_kmh=(70.0, 80.0, 90.0),
            classes=("C",),
            length_m=600.0,
            source="imu",
        ),
    )


@pytest.mark.parametrize("rate", [994.7, 1001.7, 832.0, 397.0])
def test_odd_rates_simply_work_from_the_command_line(
    tmp_path, micro_car, small_imu_ridge, rate, capsys
):
    from road_id.identification.model_file import save_model

    model = save_model(small_imu_ridge, tmp_path / "ridge.npz")
    drive = tmp_path / "drive.csv"
    assert (
        main(
            [
                "simulate",
                "--imu-rate-hz",
                str(rate),
                "--length-m",
                "400",
                "--speed-kmh",
                "80",
                "--noise",
                "0.04",
                "--seed",
                str(HELDOUT_SEED_BASE + 84_000 + int(rate)),
                "--out",
                str(drive),
            ]
        )
        == 0
    )
    header = drive.read_text().splitlines()[0].split(",")
    assert "pitch_acc_radps2" not in header and {"imu_accel_x_mps2", "gyro_z_radps"} <= set(header)
    capsys.readouterr()
    assert (
        main(["identify", str(drive), "--model", str(model), "--out", str(tmp_path / "est.csv")])
        == 0
    )
    out = capsys.readouterr().out
    err = float(out.split("relative RMS error ")[1].split(",")[0])
    assert err < 0.15, out  # a three-speed, one-class ridge: it works, the default model is better


def test_model_argument_wins_over_first_use_training(micro_car, small_imu_ridge, tmp_path):
    from road_id.identification.model_file import save_model

    path = save_model(small_imu_ridge, tmp_path / "m.npz")
    m = from_drive(
        _drive(micro_car, HELDOUT_SEED_BASE + 85_000, 80.0, "C", 397.0, 0.03, length=300.0),
        source="imu",
        use_roll=False,
    )
    heard: list[str] = []
    identifier = build_identifier(micro_car, model_path=path, progress=heard.append)
    est = identify_measurements(identifier, m)
    assert len(est) > 0 and est.method == "ridge" and not heard


def test_live_path_equals_offline_on_a_jittered_lossy_odd_rate_stream(offset_car, tmp_path):
    """ImuStreamConverter -> OnlineIdentifier (the node's path) gives the offline profile."""
    from road_id.identification.online import OnlineIdentifier
    from road_id.signals import from_imu
    from road_id.streaming import ImuStreamConverter

    rate = 397.0
    model = train(
        offset_car,
        TrainingSpec(
            method="ridge", speeds_kmh=(70.0, 80.0), classes=("C",), length_m=500.0, source="imu"
        ),
    )
    drive = _drive(
        offset_car,
        HELDOUT_SEED_BASE + 86_000,
        75.0,
        "C",
        rate,
        0.04,
        jitter=2e-4,
        drop=0.01,
        length=500.0,
    )
    m = from_imu(
        drive.time_s,
        drive.speed_mps,
        drive.specific_force,
        drive.gyro,
        pose=offset_car.imu_pose,
        use_roll=False,
        input_rate_hz=rate,
    )
    offline = identify_measurements(LearnedIdentifier(model), m)
    conv = ImuStreamConverter(rate, pose=offset_car.imu_pose)
    online = OnlineIdentifier(LearnedIdentifier(model), conv.rate_hz)  # fed the 400 Hz grid
    dist = front_axle_distance(m.time_s, m.speed_mps)
    parts, start_d = [], None
    for i in range(0, len(drive), 8):  # 20 ms batches, as the node hands them on
        chunk = conv.push(
            drive.time_s[i : i + 8],
            drive.speed_mps[i : i + 8],
            drive.specific_force[i : i + 8],
            drive.gyro[i : i + 8],
        )
        if not len(chunk):
            continue
        if start_d is None:  # the node takes this from odometry
            start_d = float(np.interp(chunk.time_s[0], m.time_s, dist))
        body = np.where(chunk.valid[:, None], chunk.body_acc, np.nan)
        parts += online.push(chunk.time_s, chunk.speed_mps, body, distance_start_m=start_d)
    d = np.concatenate([p.distance_m for p in parts])
    v = np.concatenate([p.avg_m for p in parts])
    assert np.all(np.diff(d) > 0) and d[-1] > offline.distance_m[-1] - 60.0
    inside = (d >= offline.distance_m[0]) & (d <= offline.distance_m[-1])
    assert inside.mean() > 0.98
    ref = np.interp(d[inside], offline.distance_m, offline.avg_m)
    assert np.max(np.abs(v[inside] - ref)) <= 1e-6 * np.max(np.abs(ref))


def _vehicle_yaml(tmp_path, position, orientation=(0.0, 0.0, 0.0), name="car.yaml"):
    from road_id.resources import default_vehicle_file

    text = default_vehicle_file().read_text()
    text = text.replace("position_m: [0.0, 0.0, 0.0]", f"position_m: {list(position)}")
    text = text.replace(
        "orientation_rpy_rad: [0.0, 0.0, 0.0]", f"orientation_rpy_rad: {list(orientation)}"
    )
    path = tmp_path / name
    path.write_text(text)
    return path


def test_a_real_imu_stream_through_the_command_line(tmp_path, capsys):
    """Vehicle YAML with the IMU pose -> simulate a jittered, lossy 397.3 Hz stream -> identify."""
    from road_id.identification.model_file import save_model
    from road_id.model.vehicle import load_vehicle

    car = _vehicle_yaml(tmp_path, LEVER_ARM_M, (0.0, 0.03, 0.2))
    vehicle = load_vehicle(car)
    model = save_model(
        train(
            vehicle,
            TrainingSpec(
                method="ridge",
                speeds_kmh=(70.0, 80.0),
                classes=("C",),
                length_m=500.0,
                source="imu",
                input_rate_hz=400.0,
            ),
        ),
        tmp_path / "ridge.npz",
    )
    drive, est = tmp_path / "drive.csv", tmp_path / "est.csv"
    assert (
        main(
            [
                "simulate",
                "--vehicle",
                str(car),
                "--imu-rate-hz",
                "397.3",
                "--jitter-s",
                "0.0002",
                "--drop-fraction",
                "0.01",
                "--speed-kmh",
                "75",
                "--length-m",
                "500",
                "--noise",
                "0.04",
                "--seed",
                str(HELDOUT_SEED_BASE + 87_000),
                "--out",
                str(drive),
            ]
        )
        == 0
    )
    capsys.readouterr()
    assert (
        main(
            [
                "identify",
                str(drive),
                "--vehicle",
                str(car),
                "--model",
                str(model),
                "--out",
                str(est),
            ]
        )
        == 0
    )
    captured = capsys.readouterr()
    assert "missing input sample(s)" in captured.err and "were bridged" in captured.err
    err = float(captured.out.split("relative RMS error ")[1].split(",")[0])
    assert err < 0.1, captured.out
    # The same model for the car without the IMU pose: refused, saying why; nothing written.
    est.unlink()
    assert main(["identify", str(drive), "--model", str(model), "--out", str(est)]) == 2
    assert "imu.position_m" in capsys.readouterr().err and not est.exists()


@pytest.mark.parametrize(
    "edit, message",
    [
        ("slow", "30.0 Hz is below the 50 Hz"),
        ("backwards", "time stamps go backwards"),
    ],
)
def test_bad_streams_exit_2_naming_the_cause(tmp_path, capsys, edit, message):
    drive, est = tmp_path / "drive.csv", tmp_path / "est.csv"
    rate = "30" if edit == "slow" else "400"
    assert main(["simulate", "--imu-rate-hz", rate, "--length-m", "200", "--out", str(drive)]) == 0
    if edit == "backwards":
        lines = drive.read_text().splitlines()
        lines[50], lines[51] = lines[51], lines[50]
        drive.write_text("\n".join(lines) + "\n")
    capsys.readouterr()
    assert main(["identify", str(drive), "--method", "kalman", "--out", str(est)]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1 and "Traceback" not in err
    assert not est.exists()
