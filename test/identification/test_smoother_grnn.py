"""grnn-smoother: the GRNN stage on the model-based smoother's profile.

A small model (two training speeds, 50 and 110 km/h, class C, 400 m drives, and one lift-off
drive of the MuJoCo car on class E) is scored on held-out drives at speeds it was not trained on
and on held-out lift-off drives; streaming equals offline; the model file round-trips.
"""

from __future__ import annotations

import pickle
from dataclasses import replace

import numpy as np
import pytest

from road_id.cli import main
from road_id.evaluation.evaluate import Case, lift_off_sigma_ratio, run_case, simulate_case
from road_id.identification.identify import identifier_for_model
from road_id.identification.model_file import load_model, save_model
from road_id.identification.online import OnlineIdentifier
from road_id.identification.profile import ProfileEstimate
from road_id.identification.smoother_features import grid_runs, lookahead_m, track_features
from road_id.identification.smoother_identifier import SmootherGRNNIdentifier
from road_id.identification.training import HELDOUT_SEED_BASE, TrainingSpec, train
from road_id.identification.tyre_load import TyreLoad
from road_id.signals import from_drive


@pytest.fixture(scope="module")
def small_model(micro_car):
    spec = TrainingSpec.for_method(
        "grnn-smoother",
        speeds_kmh=(50.0, 110.0),
        classes=("C",),
        length_m=400.0,
        lift_off=((80.0, "E"),),
    )
    return train(micro_car, spec)


def _case(method: str, k: int, speed: float, cls: str = "C", length: float = 500.0) -> Case:
    return Case(method, speed, cls, 0.05, False, HELDOUT_SEED_BASE + 1300 + k, length_m=length)


def test_the_spec_takes_the_estimators_defaults_and_explicit_fields_win():
    spec = TrainingSpec.for_method("grnn-smoother")
    assert spec.speeds_kmh[0] == 30.0 and spec.speeds_kmh[-1] == 130.0 and spec.length_m == 600.0
    assert TrainingSpec.for_method("grnn-smoother", length_m=300.0).length_m == 300.0
    assert TrainingSpec.for_method("grnn").speeds_kmh == TrainingSpec().speeds_kmh
    with pytest.raises(ValueError, match="lift-off needs engine 'multibody'"):
        TrainingSpec.for_method("grnn-smoother", tyre_model="lift_off")
    with pytest.raises(ValueError, match="body accelerations only"):
        TrainingSpec.for_method("grnn-smoother", engine="multibody", source="imu")


@pytest.mark.parametrize("k, speed, cls", [(1, 80.0, "C"), (2, 130.0, "D"), (3, 35.0, "B")])
def test_between_and_beyond_its_training_speeds_it_is_as_good_as_the_smoother(
    micro_car, small_model, k, speed, cls
):
    case = _case("grnn-smoother", k, speed, cls, length=min(500.0, 12.0 * speed))
    drive = simulate_case(micro_car, case)
    ours, _, _ = run_case(micro_car, case, {case.model_key: small_model}, drive)
    smoother, _, _ = run_case(micro_car, replace(case, method="kalman"), {}, drive)
    error = ours.scores["avg"]["relative_rms_error"]
    assert error <= 0.05
    assert error <= smoother.scores["avg"]["relative_rms_error"] + 0.005


def test_features_restart_at_a_hole_and_look_ahead_no_further_than_declared(micro_car):
    load = TyreLoad(micro_car)
    d = np.r_[np.arange(0, 100, 0.1), np.arange(150, 250, 0.1)]
    e = np.sin(2 * np.pi * d / 7.0) * 1e-2
    f = track_features(e, np.full(d.size, 20.0), d, 0.1, load)
    assert grid_runs(d, 0.1) == [(0, 1000), (1000, 2000)]
    # The second run's features do not depend on the first run.
    alone = track_features(e[1000:], np.full(1000, 20.0), d[1000:], 0.1, load)
    np.testing.assert_allclose(f.z[1000:], alone.z, atol=1e-12)
    # Changing the profile beyond the look-ahead of a point leaves its features unchanged.
    i = 500
    later = e.copy()
    later[i + int(round(lookahead_m(micro_car.wheelbase_m) / 0.1)) + 1 : 1000] += 0.05
    g = track_features(later, np.full(d.size, 20.0), d, 0.1, load)
    np.testing.assert_allclose(g.z[: i + 1], f.z[: i + 1], atol=1e-12)


def _pushed(identifier, m) -> list[ProfileEstimate]:
    online = OnlineIdentifier(identifier, m.rate_hz)
    parts = []
    body = np.where(m.valid[:, None], m.body_acc, np.nan)
    for start in range(0, len(m), 997):
        sl = slice(start, start + 997)
        parts += online.push(m.time_s[sl], m.speed_mps[sl], body[sl])
    return parts + online.flush()


def test_streaming_corrects_what_the_smoother_streams_exactly_as_offline(micro_car, small_model):
    case = _case("grnn-smoother", 4, 75.0, length=550.0)
    m = from_drive(simulate_case(micro_car, case), use_roll=False)
    ident = identifier_for_model(small_model, micro_car)
    assert isinstance(ident, SmootherGRNNIdentifier)
    parts = _pushed(ident, m)
    smoother_parts = _pushed(ident.smoother, m)
    d = np.concatenate([p.distance_m for p in parts])
    v = np.concatenate([p.avg_m for p in parts])
    assert np.all(np.diff(d) > 0) and d.size > 2000  # every point once, in order
    # The same smoother output, corrected as a whole: the streamed correction is exact.
    ks = ProfileEstimate.concatenate(smoother_parts)
    speed = np.interp(ks.time_s, m.time_s, m.speed_mps)
    whole = small_model.estimator.correct(ks, speed, TyreLoad(micro_car))
    np.testing.assert_allclose(d, whole.distance_m[: d.size], atol=1e-9)
    np.testing.assert_allclose(v, whole.avg_m[: d.size], rtol=0, atol=1e-12)
    # And the stream is the offline estimate up to the smoother's own live/offline difference.
    offline = ident.estimate(m)
    ref = np.interp(d, offline.distance_m, offline.avg_m)
    assert np.sqrt(np.mean((v - ref) ** 2)) < 0.1 * np.std(offline.avg_m)
    assert np.all(np.isfinite(np.concatenate([p.sigma_avg_m for p in parts])))


def test_streaming_is_exact_where_the_lift_off_stage_works(micro_car, small_model):
    m = from_drive(simulate_case(micro_car, _lift_off_case(3, length=450.0)), use_roll=False)
    ident = identifier_for_model(small_model, micro_car)
    parts = _pushed(ident, m)
    ks = ProfileEstimate.concatenate(_pushed(ident.smoother, m))
    speed = np.interp(ks.time_s, m.time_s, m.speed_mps)
    whole = small_model.estimator.correct(ks, speed, TyreLoad(micro_car))
    d = np.concatenate([p.distance_m for p in parts])
    v = np.concatenate([p.avg_m for p in parts])
    s = np.concatenate([p.sigma_avg_m for p in parts])
    assert d.size > 1500 and whole.lift_off_fraction > 0.05
    np.testing.assert_allclose(v, whole.avg_m[: d.size], rtol=0, atol=1e-12)
    np.testing.assert_allclose(s, whole.sigma_avg_m[: d.size], rtol=0, atol=1e-12)


def test_the_model_file_round_trips_and_names_the_smoother_stage(micro_car, small_model, tmp_path):
    path = save_model(small_model, tmp_path / "gs.npz")
    loaded = load_model(path, micro_car)
    assert loaded.estimator.shrink == small_model.estimator.shrink
    case = _case("grnn-smoother", 5, 90.0, length=300.0)
    m = from_drive(simulate_case(micro_car, case), use_roll=False)
    a = identifier_for_model(small_model, micro_car).estimate(m)
    # what road-id batch sends to its dask workers
    b = pickle.loads(pickle.dumps(identifier_for_model(loaded, micro_car))).estimate(m)
    assert a.method == "grnn-smoother"
    np.testing.assert_allclose(a.avg_m, b.avg_m, rtol=0, atol=1e-12)
    np.testing.assert_allclose(a.sigma_avg_m, b.sigma_avg_m, rtol=0, atol=1e-12)
    assert np.all(a.sigma_avg_m > 0)


def test_train_refuses_a_lift_off_tyre_on_the_linear_car(tmp_path, capsys):
    code = main(
        [
            "train",
            "--method",
            "grnn-smoother",
            "--tyre-model",
            "lift_off",
            "--out",
            str(tmp_path / "m.npz"),
        ]
    )
    assert code == 2
    assert "lift-off needs engine 'multibody'" in capsys.readouterr().err
    assert not (tmp_path / "m.npz").exists()


def _lift_off_case(k: int, length: float = 400.0) -> Case:
    return Case(
        "grnn-smoother",
        80.0,
        "E",
        0.05,
        False,
        HELDOUT_SEED_BASE + 1350 + k,
        "multibody",
        length,
        "lift-off",
        tyre_model="lift_off",
    )


@pytest.mark.parametrize("k", [1, 2])
def test_on_a_road_where_the_tyres_leave_it_it_beats_the_smoother_and_says_so(
    micro_car, small_model, k
):
    assert small_model.estimator.lift_off is not None
    case = _lift_off_case(k)
    drive = simulate_case(micro_car, case)
    ours, est, _ = run_case(micro_car, case, {case.model_key: small_model}, drive)
    smoother, kest, _ = run_case(micro_car, replace(case, method="kalman"), {}, drive)
    error = ours.scores["avg"]["relative_rms_error"]
    kalman_error = smoother.scores["avg"]["relative_rms_error"]
    print(f"lift-off E: {error:.3f} vs kalman {kalman_error:.3f}; {ours.note}")
    assert error <= 0.85 * kalman_error
    _, ratio = lift_off_sigma_ratio(drive, est)
    assert ratio >= 1.5  # the road under an airborne tyre is less certain
    assert est.lift_off_fraction > 0.05  # and flagged
    assert np.all(np.isfinite(est.sigma_avg_m)) and np.all(est.sigma_avg_m > 0)


def test_a_model_file_without_the_lift_off_stage_still_loads(micro_car, small_model, tmp_path):
    path = save_model(small_model, tmp_path / "gs.npz")
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files if not k.startswith("lift_off")}
    old = tmp_path / "old.npz"
    np.savez_compressed(old, **arrays)
    loaded = load_model(old, micro_car)
    assert loaded.estimator.lift_off is None
    full = load_model(path, micro_car).estimator.lift_off
    assert full is not None and full.shrink == small_model.estimator.lift_off.shrink
