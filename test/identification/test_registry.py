"""The identifier registry: one list, and adding an identifier is one module and one entry."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import pytest

from road_id.cli import build_parser
from road_id.errors import UserError
from road_id.identification import registry
from road_id.identification.dataset import TrainingDrives
from road_id.identification.estimators import SpeedRidge, train_speed_ridge
from road_id.identification.identify import build_identifier, identify_measurements
from road_id.identification.model_file import load_model, save_model
from road_id.identification.online import OnlineIdentifier
from road_id.identification.training import TrainingSpec, train
from road_id.model.iso8608 import class_gd_n0
from road_id.model.road import make_profile
from road_id.model.simulation import simulate_drive
from road_id.nodes.common.parameters import check_value
from road_id.nodes.road_identifier import SPECS
from road_id.signals import from_drive


@dataclass
class ShortRidge(SpeedRidge):
    """The example of docs/identifiers/README.md, verbatim."""

    method = "ridge-short"

    @classmethod
    def fit(cls, drives: TrainingDrives) -> "ShortRidge":
        config = replace(drives.config, window_s=(-0.5, 0.5))
        return cls(**vars(train_speed_ridge(drives.first, drives.validation, config)))


@pytest.fixture
def with_short_ridge(monkeypatch):
    entry = registry.Entry(
        "ridge-short", "linear window filter (+-0.5 s) per training speed", estimator=ShortRidge
    )
    monkeypatch.setattr(registry, "ENTRIES", (*registry.ENTRIES, entry))
    return entry


def test_every_consumer_reads_the_one_list():
    assert registry.names()[0] == registry.DEFAULT == "grnn-smoother"
    assert set(registry.names()) == {
        "grnn",
        "ridge",
        "kalman",
        "grnn-smoother",
        "grnn-lowlatency",
        "grnn-window",
        "grnn-paper",
    }
    assert "kalman" not in registry.learned_names()
    choices = {
        a.dest: a.choices
        for sp in build_parser()._subparsers._group_actions
        for name, p in sp.choices.items()
        if name == "identify"
        for a in p._actions
    }
    assert tuple(choices["method"]) == registry.names()
    assert SPECS["method"].choices == registry.names()
    assert check_value("method", SPECS["method"], "kalman") is None
    assert check_value("method", SPECS["method"], "magic") is not None
    with pytest.raises(UserError, match="unknown identifier 'magic'"):
        registry.entry("magic")
    with pytest.raises(UserError, match="needs no training"):
        registry.learned_entry("kalman")


def test_one_more_identifier_is_one_class_and_one_entry(with_short_ridge, micro_car, tmp_path):
    assert "ridge-short" in registry.names() and "ridge-short" in registry.learned_names()
    spec = TrainingSpec(method="ridge-short", speeds_kmh=(80.0,), classes=("C",), length_m=500.0)
    model = train(micro_car, spec)
    assert model.config.window_s == (-0.5, 0.5)
    path = save_model(model, tmp_path / "short.npz")
    assert type(load_model(path, micro_car).estimator) is ShortRidge
    road = make_profile(class_gd_n0("C"), 520.0, seed=500_321, x0_m=-10.0)
    drive = simulate_drive(
        micro_car,
        road,
        80 / 3.6,
        duration_s=500 / (80 / 3.6),
        noise=0.05,
        seed=500_321,
        start_m=0.0,
    )
    m = from_drive(drive, use_roll=False)
    identifier = build_identifier(micro_car, model_path=path)
    est = identify_measurements(identifier, m)
    assert est.method == "ridge-short" and len(est) > 3000
    # Streaming works without any code for it, and equals offline.
    online = OnlineIdentifier(identifier, m.rate_hz)
    parts = [
        p
        for s in range(0, len(m), 500)
        for p in online.push(
            m.time_s[s : s + 500],
            m.speed_mps[s : s + 500],
            m.body_acc[s : s + 500],
            valid=m.valid[s : s + 500],
        )
    ]
    d = np.concatenate([p.distance_m for p in parts])
    avg = np.concatenate([p.avg_m for p in parts])
    ref = np.interp(d, est.distance_m, est.avg_m)
    assert d.size > 2000
    assert np.sqrt(np.mean((avg - ref) ** 2)) < 1e-6 * max(np.sqrt(np.mean(ref**2)), 1e-9) + 1e-9


def test_a_model_file_chooses_its_own_method(micro_car, tmp_path):
    spec = TrainingSpec(method="ridge", speeds_kmh=(80.0,), classes=("C",), length_m=400.0)
    path = save_model(train(micro_car, spec), tmp_path / "r.npz")
    assert build_identifier(micro_car, model_path=path).name == "ridge"
    with pytest.raises(UserError, match="does not match the model's method"):
        build_identifier(micro_car, model_path=path, method="grnn")
    with pytest.raises(UserError, match="trained without roll"):
        build_identifier(micro_car, model_path=path, use_roll=True)
