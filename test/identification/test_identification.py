"""Identification on held-out drives: the paper's GRNN, the default GRNN, model files, bad input.

Every accuracy figure here is measured on roads the model never saw (seeds from the held-out
range, speeds and classes outside training) against band-limited ground truth.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from road_id.errors import UserError
from road_id.evaluation.evaluate import Case, check_held_out, run_case, simulate_case
from road_id.identification.learned import LearnedIdentifier
from road_id.identification.model_file import load_model, save_model
from road_id.identification.online import OnlineIdentifier
from road_id.identification.training import HELDOUT_SEED_BASE, TrainingSpec, train
from road_id.signals import from_drive

SMALL = TrainingSpec(
    method="ridge",
    speeds_kmh=(70.0, 80.0, 90.0),
    classes=("C",),
    length_m=800.0,
    window_s=(-1.0, 1.0),
)  # the +-1 s linear inverse of the acceptance


@pytest.fixture(scope="module")
def small_ridge(micro_car):
    return train(micro_car, SMALL)


@pytest.fixture(scope="module")
def paper_grnn(micro_car):
    return train(micro_car, replace(SMALL, method="grnn-paper", speeds_kmh=(80.0,)))


def _case(
    method: str,
    k: int,
    speed: float = 80.0,
    cls: str = "C",
    roll: bool = False,
    length: float = 800.0,
) -> Case:
    return Case(method, speed, cls, 0.05, roll, HELDOUT_SEED_BASE + 900 + k, length_m=length)


def test_paper_literal_grnn_has_no_skill_on_a_held_out_road(micro_car, paper_grnn):
    result, _, _ = run_case(micro_car, _case("grnn-paper", 1), {("grnn-paper", False): paper_grnn})
    assert abs(result.scores["raw_avg"]["correlation"]) < 0.35
    assert result.scores["raw_avg"]["relative_rms_error"] > 0.9
    assert result.scores["avg"]["correlation"] < 0.5


def test_paper_literal_grnn_looks_good_only_on_its_training_road(micro_car, paper_grnn):
    from road_id.evaluation.evaluate import _paper_on_training_road

    leak = _paper_on_training_road(micro_car, paper_grnn)
    assert (
        leak["training_road"]["raw_left"]["correlation"] > 0.8
    )  # memorised: what the paper's check shows
    assert abs(leak["held_out_road"]["raw_left"]["correlation"]) < 0.35  # and what is really there


def test_evaluation_refuses_the_training_drives(paper_grnn):
    with pytest.raises(UserError, match="own training drives"):
        check_held_out(paper_grnn, [paper_grnn.seeds[0]])
    check_held_out(paper_grnn, [HELDOUT_SEED_BASE + 1])
    assert max(paper_grnn.seeds) < HELDOUT_SEED_BASE


def test_ridge_works_at_a_training_speed_on_a_held_out_road(micro_car, small_ridge):
    result, _, _ = run_case(micro_car, _case("ridge", 2), {("ridge", False): small_ridge})
    assert result.scores["avg"]["relative_rms_error"] <= 0.08
    assert result.scores["avg"]["correlation"] >= 0.99


@pytest.mark.slow
@pytest.mark.parametrize(
    "speed, cls, bound",
    [
        (80.0, "C", 0.10),
        (55.0, "C", 0.15),
        (75.0, "C", 0.15),
        (105.0, "C", 0.15),
        (80.0, "B", 0.15),
        (80.0, "D", 0.15),
    ],
)
def test_default_grnn_on_held_out_roads_speeds_and_classes(
    micro_car, default_grnn, speed, cls, bound
):
    k = int(speed) * 10 + ord(cls)
    result, _, _ = run_case(
        micro_car, _case("grnn", k, speed, cls, length=1000.0), {("grnn", False): default_grnn}
    )
    avg = result.scores["avg"]
    assert avg["relative_rms_error"] <= bound, avg
    if (speed, cls) == (80.0, "C"):
        assert avg["correlation"] >= 0.99
    assert (
        speed not in default_grnn.spec.speeds_kmh
        or cls not in default_grnn.spec.classes
        or speed == 80.0
    )


def test_model_file_round_trip_and_refusals(tmp_path, micro_car, small_ridge):
    path = save_model(small_ridge, tmp_path / "ridge.npz")
    loaded = load_model(path, micro_car)
    drive = simulate_case(micro_car, _case("ridge", 3, length=300.0))
    a = LearnedIdentifier(small_ridge).estimate(from_drive(drive, use_roll=False))
    b = LearnedIdentifier(loaded).estimate(from_drive(drive, use_roll=False))
    np.testing.assert_array_equal(a.avg_m, b.avg_m)
    # another vehicle
    other = replace(micro_car, mass_kg=micro_car.mass_kg * 1.2, name="heavier")
    with pytest.raises(UserError, match="trained for vehicle 'micro_car'"):
        load_model(path, other)
    # truncated and corrupt files
    data = path.read_bytes()
    (tmp_path / "cut.npz").write_bytes(data[: len(data) // 2])
    with pytest.raises(UserError, match="corrupt or truncated"):
        load_model(tmp_path / "cut.npz")
    (tmp_path / "junk.npz").write_bytes(b"not a model at all")
    with pytest.raises(UserError, match="not a readable road_id model"):
        load_model(tmp_path / "junk.npz")
    np.savez(tmp_path / "other.npz", weights=np.zeros(3))
    with pytest.raises(UserError, match="not a road_id model file"):
        load_model(tmp_path / "other.npz")
    with pytest.raises(UserError, match="does not exist"):
        load_model(tmp_path / "missing.npz")


def test_nan_and_inf_samples_are_masked_and_reported(micro_car, small_ridge):
    drive = simulate_case(micro_car, _case("ridge", 4, length=500.0))
    m = from_drive(drive, use_roll=False)
    m.body_acc[10_000:10_050, 0] = np.nan
    m.body_acc[12_000, 2] = np.inf
    m.valid &= np.all(np.isfinite(m.body_acc[:, [0, 2]]), axis=1)
    est = LearnedIdentifier(small_ridge).estimate(m)
    assert len(est) > 0 and np.all(np.isfinite(est.avg_m)) and np.all(np.isfinite(est.sigma_avg_m))
    assert len(est.gaps) >= 1
    t_gap = drive.time_s[10_000]
    assert not np.any(
        np.abs(est.time_s - t_gap) < 0.5
    )  # no estimate whose window saw the bad samples


def test_online_identifier_equals_offline_away_from_the_edges(micro_car, small_ridge):
    drive = simulate_case(micro_car, _case("ridge", 5, length=700.0))
    m = from_drive(drive, use_roll=False)
    offline = LearnedIdentifier(small_ridge).estimate(m)
    online = OnlineIdentifier(LearnedIdentifier(small_ridge), m.rate_hz)
    parts = []
    body = np.where(m.valid[:, None], m.body_acc, np.nan)  # what the resampler masked, marked
    for start in range(0, len(m), 37):
        parts += online.push(
            m.time_s[start : start + 37], m.speed_mps[start : start + 37], body[start : start + 37]
        )
    d = np.concatenate([p.distance_m for p in parts])
    v = np.concatenate([p.avg_m for p in parts])
    assert np.all(np.diff(d) > 0)  # every point once, in order
    ref = np.interp(d, offline.distance_m, offline.avg_m)
    assert np.max(np.abs(v - ref)) <= 1e-9 + 1e-6 * np.max(np.abs(ref))
    assert d[-1] > offline.distance_m[-1] - 50.0  # the latency is the look-ahead, not more


@pytest.mark.slow
def test_grnn_with_roll_separates_the_tracks(micro_car):
    # A smaller spec than the default model's (training speeds around the drive's 80 km/h).
    spec = TrainingSpec.for_method(
        "grnn", use_roll=True, speeds_kmh=(70.0, 80.0, 90.0), classes=("C", "D"), length_m=1000.0
    )
    model = train(micro_car, spec)
    result, est, _ = run_case(
        micro_car, _case("grnn", 7, roll=True, length=1000.0), {("grnn", True): model}
    )
    assert est.tracks_separable
    assert result.scores["left"]["relative_rms_error"] <= 0.15, result.scores["left"]
    assert result.scores["right"]["relative_rms_error"] <= 0.15, result.scores["right"]
