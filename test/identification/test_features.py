"""Feature plumbing: FIR window filters equal explicit window matrices; decimation and masks."""

from __future__ import annotations

import numpy as np

from road_id.identification.features import (
    FeatureConfig,
    apply_window_filter,
    decimate,
    trailing_rms,
    window_matrix,
    window_valid,
)
from road_id.signals import from_body


def test_window_filter_equals_the_window_matrix_product():
    rng = np.random.default_rng(0)
    acc = rng.standard_normal((700, 3))
    valid = np.ones(700, dtype=bool)
    cfg = FeatureConfig(rate_hz=200.0, window_s=(-0.3, 0.2), tap_step=2, use_roll=True)
    w = rng.standard_normal((cfg.n_features, 3))
    X, ok = window_matrix(acc, valid, cfg)
    direct = X.astype(float) @ w
    fir = apply_window_filter(acc, w, cfg)
    np.testing.assert_allclose(fir[ok], direct[ok], rtol=1e-5, atol=1e-5)
    # rows whose window leaves the record are not valid
    assert not ok[:60].any() and not ok[-40:].any() and ok[60:-40].all()


def test_window_valid_masks_every_row_touching_a_bad_sample():
    valid = np.ones(200, dtype=bool)
    valid[100] = False
    cfg = FeatureConfig(rate_hz=100.0, window_s=(-0.05, 0.05), tap_step=1)
    ok = window_valid(valid, cfg)
    assert not ok[95:106].any() and ok[10:95].all() and ok[106:195].all()


def test_decimation_keeps_absolute_alignment_and_flags_bad_input():
    t = np.arange(4000) / 1000.0
    acc = np.sin(2 * np.pi * 2 * t)
    acc[1500] = np.nan
    m = from_body(t, 20.0, acc, acc)
    dec = decimate(m, 200.0)
    np.testing.assert_array_equal(dec.time_s, t[::5])
    assert np.all(np.isfinite(dec.acc[:, [0, 2]]))
    assert not dec.valid[300] and dec.valid[100] and dec.valid[500]
    # a 2 Hz sine passes the anti-alias filter unchanged
    np.testing.assert_allclose(
        dec.acc[50:-50, 0], np.sin(2 * np.pi * 2 * dec.time_s[50:-50]), atol=1e-2
    )


def test_trailing_rms_is_a_causal_window():
    x = np.concatenate([np.ones(100), 3 * np.ones(100)])
    r = trailing_rms(x, np.ones(200, dtype=bool), 50, 1e-6)
    assert r[99] == 1.0 and r[160] == 3.0 and 1.0 < r[120] < 3.0
