"""grnn-lowlatency: the default GRNN's design on a window reaching 1 s ahead."""

from __future__ import annotations

import numpy as np
import pytest

from road_id.cli import main
from road_id.evaluation.evaluate import Case, run_case
from road_id.identification.learned import LearnedIdentifier
from road_id.identification.low_latency import LOOKAHEAD_S
from road_id.identification.training import HELDOUT_SEED_BASE, TrainingSpec, train


def test_it_trains_on_its_own_window_and_publishes_about_a_second_late(micro_car):
    spec = TrainingSpec.for_method(
        "grnn-lowlatency", speeds_kmh=(80.0,), classes=("C",), length_m=500.0
    )
    assert spec.window_s == (-3.0, LOOKAHEAD_S)
    model = train(micro_car, spec)
    latency = LearnedIdentifier(model).stream(1000.0, 0.1, 0.5).latency_s(80 / 3.6)
    assert LOOKAHEAD_S < latency < LOOKAHEAD_S + 0.1
    case = Case(
        "grnn-lowlatency", 80.0, "C", 0.05, False, HELDOUT_SEED_BASE + 1401, length_m=500.0
    )
    result, est, _ = run_case(micro_car, case, {case.model_key: model})
    # One training drive: worse than the default spec's 0.055, still a road (correlation).
    assert result.scores["avg"]["relative_rms_error"] < 0.2
    assert result.scores["avg"]["correlation"] > 0.95
    assert np.all(np.isfinite(est.avg_m))


@pytest.mark.parametrize("window", ["-3", "1,-3", "-3,nan", "-100,1"])
def test_train_refuses_a_bad_window(window, tmp_path, capsys):
    out = tmp_path / "m.npz"
    code = main(
        ["train", "--method", "grnn-lowlatency", f"--window-s={window}", "--out", str(out)]
    )
    assert code == 2
    assert "--window-s" in capsys.readouterr().err
    assert not out.exists()
