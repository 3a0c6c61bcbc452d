"""GRNN (Nadaraya-Watson) core against independent references: naive loop, pyGRNN, truth."""

from __future__ import annotations

import io
import warnings

import numpy as np
import pytest

from road_id.identification.grnn import (
    GRNN,
    contiguous_folds,
    relative_rms_error,
    select_spread,
    select_spread_blocked_cv,
)


def naive_grnn(X, Y, Q, spread):
    """Direct float64 Nadaraya-Watson: a loop over queries, np.exp of every kernel value.

    Uses the per-query maximum log-weight so that it stays defined far from the data.
    Returns mean (m, k), std (m, k), log of the summed kernel weight (m,).
    """
    X, Y, Q = (np.asarray(a, dtype=np.float64) for a in (X, Y, Q))
    Y = Y.reshape(len(Y), -1)
    spread = np.broadcast_to(np.asarray(spread, dtype=np.float64), (X.shape[1],))
    mean = np.empty((len(Q), Y.shape[1]))
    std = np.empty_like(mean)
    log_mass = np.empty(len(Q))
    for i, q in enumerate(Q):
        logw = np.array([-np.sum(((x - q) / spread) ** 2) / 2.0 for x in X])
        top = logw.max()
        w = np.exp(logw - top)
        mean[i] = w @ Y / w.sum()
        std[i] = np.sqrt(w @ (Y - mean[i]) ** 2 / w.sum())
        log_mass[i] = top + np.log(w.sum())
    return mean, std, log_mass


def random_problem(rng, n=300, m=40, d=3, k=None):
    X = rng.uniform(-1.0, 2.0, size=(n, d))
    Q = rng.uniform(-1.2, 2.2, size=(m, d))
    shape = (n,) if k is None else (n, k)
    y = 3.0 + rng.standard_normal(shape)
    return X, y, Q


@pytest.mark.parametrize("spread", [0.4, np.array([0.3, 0.7, 1.5])], ids=["iso", "aniso"])
@pytest.mark.parametrize("k", [None, 3], ids=["1out", "3out"])
def test_matches_naive_float64(spread, k):
    rng = np.random.default_rng(1)
    X, y, Q = random_problem(rng, k=k)
    pred = GRNN(spread, batch_size=7).fit(X, y).predict_full(Q)
    ref_mean, ref_std, ref_log_mass = naive_grnn(X, y, Q, spread)
    if k is None:
        ref_mean, ref_std = ref_mean[:, 0], ref_std[:, 0]
    assert pred.mean.shape == ref_mean.shape
    np.testing.assert_allclose(pred.mean, ref_mean, rtol=1e-12, atol=0)
    np.testing.assert_allclose(pred.log_mass, ref_log_mass, rtol=0, atol=1e-12)
    # std is a difference of moments: absolute precision eps * E[(y - mean y)^2]
    np.testing.assert_allclose(pred.std, ref_std, rtol=1e-9, atol=1e-12)
    assert not pred.out_of_distribution.any()


@pytest.mark.parametrize(
    "kwargs", [dict(), dict(dtype=np.float32), dict(n_centres=40, cluster_model="linear")]
)
def test_threads_give_identical_results(kwargs):
    rng = np.random.default_rng(23)
    X, y, Q = random_problem(rng, n=400, m=301, k=2)
    one = GRNN(0.4, batch_size=16, **kwargs).fit(X, y)
    two = GRNN(0.4, batch_size=16, n_threads=3, **kwargs).fit(X, y)
    a, b = one.predict_full(Q), two.predict_full(Q)
    np.testing.assert_array_equal(a.mean, b.mean)
    np.testing.assert_array_equal(a.std, b.std)
    np.testing.assert_array_equal(a.log_mass, b.log_mass)


def test_multi_output_equals_per_column_fits():
    rng = np.random.default_rng(2)
    X, y, Q = random_problem(rng, k=3)
    both = GRNN(0.5).fit(X, y).predict(Q)
    for j in range(3):
        np.testing.assert_allclose(both[:, j], GRNN(0.5).fit(X, y[:, j]).predict(Q), rtol=1e-13)


@pytest.mark.parametrize("sigma", [0.3, [0.2, 0.5, 1.0]], ids=["iso", "aniso"])
def test_matches_pygrnn(sigma):
    from pyGRNN import GRNN as PyGRNN

    rng = np.random.default_rng(3)
    X, y, Q = random_problem(rng, n=500, m=100)
    # pyGRNN's fit calls np.seterr globally; errstate restores the error handling afterwards
    with warnings.catch_warnings(), np.errstate():
        warnings.simplefilter("ignore")
        ref = PyGRNN(sigma=sigma, calibration=None).fit(X, y).predict(Q)
    ours = GRNN(np.asarray(sigma, dtype=float)).fit(X, y).predict(Q)
    assert ref.shape == ours.shape
    assert np.max(np.abs(ours - ref) / np.abs(ref)) <= 1e-9


def test_float32_agrees_with_float64():
    rng = np.random.default_rng(4)
    X, y, Q = random_problem(rng, n=2000, m=300, k=2)
    p64 = GRNN(0.3).fit(X, y).predict_full(Q)
    p32 = GRNN(0.3, dtype=np.float32, batch_size=50).fit(X, y).predict_full(Q)
    assert p32.mean.dtype == np.float64
    assert np.max(np.abs(p32.mean - p64.mean) / np.abs(p64.mean)) <= 1e-4
    np.testing.assert_allclose(p32.std, p64.std, rtol=1e-3, atol=1e-4 * np.std(y))
    np.testing.assert_allclose(p32.log_mass, p64.log_mass, atol=1e-4)


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
@pytest.mark.parametrize("distance", [1e3, 1e6, 1e150], ids=["1e3", "1e6", "1e150"])
def test_far_query_is_finite_nearest_target_and_ood(dtype, distance):
    rng = np.random.default_rng(5)
    X = rng.uniform(0.0, 1.0, size=(200, 2))
    y = rng.standard_normal(200)
    spread = 0.05
    direction = np.array([0.6, 0.8])
    q = 0.5 + distance * spread * direction[None, :]
    pred = GRNN(spread, dtype=dtype).fit(X, y).predict_full(q)
    # |x - q|^2 - |q|^2, which keeps the ranking resolvable when |q| dwarfs |x|
    nearest = np.argmin(np.sum(X * X, axis=1) - 2.0 * X @ q[0])
    assert np.all(np.isfinite(pred.mean)) and np.all(np.isfinite(pred.std))
    assert pred.mean[0] == pytest.approx(y[nearest], rel=1e-9)
    assert pred.out_of_distribution[0] and not pred.invalid_input[0]
    assert pred.log_mass[0] < np.log(1e-3)


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_underflowing_query_matches_log_sum_exp_reference(dtype):
    """Twelve spreads out every float32 weight underflows: the float64 fallback matches LSE."""
    rng = np.random.default_rng(6)
    X = rng.uniform(0.0, 1.0, size=(300, 2))
    y = rng.standard_normal((300, 2))
    spread = 0.1
    Q = np.array([[0.5 + 1.8, 0.5], [-1.0, 1.9], [0.3, 0.4]])
    pred = GRNN(spread, dtype=dtype).fit(X, y).predict_full(Q)
    ref_mean, ref_std, ref_log_mass = naive_grnn(X, y, Q, spread)
    tol = 1e-12 if dtype == np.float64 else 1e-4
    np.testing.assert_allclose(pred.mean, ref_mean, rtol=tol)
    np.testing.assert_allclose(pred.log_mass, ref_log_mass, rtol=tol)
    assert list(pred.out_of_distribution) == [True, True, False]


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_non_finite_query_rows_are_masked(dtype):
    rng = np.random.default_rng(7)
    X, y, Q = random_problem(rng, k=2)
    model = GRNN(0.5, dtype=dtype).fit(X, y)
    clean = model.predict_full(Q)
    bad = Q.copy()
    bad[3, 0] = np.nan
    bad[5, 2] = np.inf
    bad[6, 1] = -np.inf
    pred = model.predict_full(bad)
    mask = np.zeros(len(Q), dtype=bool)
    mask[[3, 5, 6]] = True
    assert not np.isnan(pred.mean).any() and not np.isnan(pred.std).any()
    np.testing.assert_array_equal(pred.invalid_input, mask)
    assert pred.out_of_distribution[mask].all()
    np.testing.assert_allclose(
        pred.mean[mask], np.broadcast_to(y.mean(axis=0), (3, 2)), rtol=1e-12
    )
    assert np.all(np.isinf(pred.std[mask])) and np.all(pred.log_mass[mask] == -np.inf)
    np.testing.assert_array_equal(pred.mean[~mask], clean.mean[~mask])
    np.testing.assert_array_equal(model.predict(bad), pred.mean)


def test_empty_query_gives_empty_outputs():
    rng = np.random.default_rng(24)
    X, y, _ = random_problem(rng, k=2)
    pred = GRNN(0.5, n_centres=10, cluster_model="linear").fit(X, y).predict_full(np.zeros((0, 3)))
    assert pred.mean.shape == (0, 2) and pred.log_mass.shape == (0,)


def test_fit_rejects_non_finite_and_bad_shapes():
    X = np.ones((10, 2))
    y = np.arange(10.0)
    with pytest.raises(ValueError, match="X holds NaN or Inf .* row 4"):
        GRNN().fit(np.where(np.arange(10)[:, None] == 4, np.nan, X), y)
    with pytest.raises(ValueError, match="y holds NaN or Inf"):
        GRNN().fit(X, np.where(np.arange(10) == 2, np.inf, y))
    with pytest.raises(ValueError, match="y must have shape"):
        GRNN().fit(X, y[:9])
    with pytest.raises(ValueError, match="anisotropic spread"):
        GRNN(np.array([1.0, 2.0, 3.0])).fit(X, y)
    model = GRNN().fit(X, y)
    with pytest.raises(ValueError, match="3 columns"):
        model.predict(np.ones((2, 3)))
    with pytest.raises(RuntimeError, match="not fitted"):
        GRNN().predict(X)


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(spread=0.0),
        dict(spread=-1.0),
        dict(spread=np.nan),
        dict(dtype=np.int32),
        dict(n_centres=0),
        dict(batch_size=0),
        dict(ood_log_mass=np.nan),
        dict(seed=1.5),
        dict(cluster_model="quadratic"),
        dict(n_threads=0),
    ],
)
def test_constructor_rejects_bad_parameters(kwargs):
    with pytest.raises(ValueError):
        GRNN(**kwargs)


# ----------------------------------------------------------------------- spread selection
def noisy_sine(rng, n):
    x = np.sort(rng.uniform(0.0, 1.0, n))[:, None]
    return x, np.sin(2 * np.pi * x[:, 0]) + 0.3 * rng.standard_normal(n)


CANDIDATES = list(np.geomspace(0.002, 0.5, 17))


def true_best_spread(X, y):
    """Return the spread whose predictions are closest to the noise-free sine on a dense grid."""
    grid = np.linspace(0.0, 1.0, 1001)[:, None]
    truth = np.sin(2 * np.pi * grid[:, 0])
    errors = [relative_rms_error(GRNN(s).fit(X, y).predict(grid), truth) for s in CANDIDATES]
    return CANDIDATES[int(np.argmin(errors))]


def test_select_spread_on_validation_set_brackets_true_optimum():
    rng = np.random.default_rng(8)
    X, y = noisy_sine(rng, 1500)
    X_val, y_val = noisy_sine(rng, 1500)
    best, scores = select_spread(lambda s: GRNN(s), X, y, X_val, y_val, CANDIDATES)
    assert set(scores) == set(CANDIDATES)
    s_true = true_best_spread(X, y)
    assert CANDIDATES[0] < s_true < CANDIDATES[-1]  # the optimum is bracketed by the grid
    assert s_true / 2 <= best <= s_true * 2
    assert scores[best] < scores[CANDIDATES[0]] and scores[best] < scores[CANDIDATES[-1]]


def test_select_spread_blocked_cv_brackets_true_optimum():
    rng = np.random.default_rng(9)
    X, y = noisy_sine(rng, 2000)
    # rows as a drive delivers them: each contiguous block covers the whole input range
    # (sorted by x, every validation block would be an extrapolation)
    order = rng.permutation(len(X))
    X, y = X[order], y[order]
    best, scores = select_spread_blocked_cv(lambda s: GRNN(s), X, y, CANDIDATES, n_folds=5)
    s_true = true_best_spread(X, y)
    assert s_true / 2 <= best <= s_true * 2
    assert min(scores.values()) == scores[best]


def test_contiguous_folds_structure():
    n, n_folds, gap = 103, 5, 3
    folds = contiguous_folds(n, n_folds, gap=gap)
    assert len(folds) == n_folds
    val_all = np.concatenate([val for _, val in folds])
    np.testing.assert_array_equal(val_all, np.arange(n))  # blocks in order, each row once
    for train, val in folds:
        assert np.all(np.diff(val) == 1)
        assert len(val) in (n // n_folds, n // n_folds + 1)
        lo, hi = val[0], val[-1]
        expected = [i for i in range(n) if i < lo - gap or i > hi + gap]
        np.testing.assert_array_equal(train, expected)


def test_blocked_cv_trains_on_the_complement_of_contiguous_blocks():
    """A recording model sees, through an index column, exactly which rows each fit got."""
    seen: list[tuple[np.ndarray, np.ndarray]] = []

    class Recorder:
        def fit(self, X, y):
            self.train = X[:, 0].astype(int)
            return self

        def predict(self, X):
            seen.append((self.train, X[:, 0].astype(int)))
            return np.ones(len(X))

    n = 50
    X = np.column_stack([np.arange(n), np.zeros(n)])
    select_spread_blocked_cv(lambda s: Recorder(), X, np.ones(n), [1.0], n_folds=4, gap=2)
    assert len(seen) == 4
    for train, val in seen:
        assert np.all(np.diff(val) == 1)
        assert not set(train) & set(range(val[0] - 2, val[-1] + 3))
        assert len(train) + len(set(range(val[0] - 2, val[-1] + 3)) & set(range(n))) == n


# -------------------------------------------------------------------------- clustered mode
def smooth_problem(rng, n):
    X = rng.standard_normal((n, 2))
    return X, np.column_stack([np.sin(X[:, 0]) * np.cos(0.5 * X[:, 1]), 0.3 * X[:, 0] * X[:, 1]])


def test_clustered_approximates_exact_on_smooth_function():
    rng = np.random.default_rng(10)
    X, y = smooth_problem(rng, 6000)
    Q, _ = smooth_problem(rng, 500)
    exact = GRNN(0.4).fit(X, y)
    clustered = GRNN(0.4, n_centres=400).fit(X, y)
    assert clustered.n_centres_ <= 400 and int(clustered.counts_.sum()) == 6000
    diff = relative_rms_error(clustered.predict(Q), exact.predict(Q))
    assert diff < 0.05
    # each centre's stored target mean is its members' mean: the weighted total is preserved
    np.testing.assert_allclose(
        clustered.counts_ @ clustered.target_mean_, y.sum(axis=0), rtol=1e-12
    )


def test_clustered_prediction_is_count_weighted_kernel_mean_over_its_centres():
    """Direct formula: weights n_c K(x, c), mean of centre means, variance incl. within-centre."""
    rng = np.random.default_rng(16)
    X, y = smooth_problem(rng, 2000)
    Q, _ = smooth_problem(rng, 30)
    spread = np.array([0.3, 0.5])
    model = GRNN(spread, n_centres=60).fit(X, y)
    c, n, mu, var = model.centres_, model.counts_, model.target_mean_, model.target_var_
    assert len(set(n.tolist())) > 1  # unequal counts, so the weighting matters
    pred = model.predict_full(Q)
    for i, q in enumerate(Q):
        w = n * np.exp(-0.5 * np.sum(((c - q) / spread) ** 2, axis=1))
        mean = w @ mu / w.sum()
        second = w @ (var + mu**2) / w.sum()
        np.testing.assert_allclose(pred.mean[i], mean, rtol=1e-11)
        np.testing.assert_allclose(pred.std[i], np.sqrt(second - mean**2), rtol=1e-7)
        assert pred.log_mass[i] == pytest.approx(np.log(w.sum()), abs=1e-11)


def naive_linear_clustered(model, Q):
    """Direct formula of the "linear" cluster model from the model's own centre statistics."""
    spread, x0 = model.spread_, model.x_offset_
    cz = (model.centres_ - x0) / spread
    n, mu, var = model.counts_, model.target_mean_, model.target_var_
    v, radius, cov = model.input_var_, model.radius_, model.target_cov_
    d = cz.shape[1]
    t = 1.0 + v
    mean = np.empty((len(Q), mu.shape[1]))
    std = np.empty_like(mean)
    log_mass = np.empty(len(Q))
    for i, q in enumerate(Q):
        z = (q - x0) / spread
        logw = np.empty(len(cz))
        shifted = np.empty_like(mu)
        for c in range(len(cz)):
            dist = np.sqrt(np.sum((z - cz[c]) ** 2))
            logw[c] = np.log(n[c]) - 0.5 * d * np.log(t[c]) - dist**2 / (2 * t[c])
            f = (
                0.0
                if v[c] == 0
                else min(1 / t[c], radius[c] / (v[c] * dist))
                if dist > 0
                else 1 / t[c]
            )
            shifted[c] = mu[c] + f * (z - cz[c]) @ cov[c]
        top = logw.max()
        w = np.exp(logw - top)
        mean[i] = w @ shifted / w.sum()
        plain = w @ mu / w.sum()
        std[i] = np.sqrt(w @ (var + mu**2) / w.sum() - plain**2)
        log_mass[i] = top + np.log(w.sum())
    return mean, std, log_mass


def member_statistics(model, X, y):
    """Recompute each centre's statistics from its members (nearest-centre labels)."""
    z = (X - model.x_offset_) / model.spread_
    cz = (model.centres_ - model.x_offset_) / model.spread_
    labels = np.argmin(((z[:, None, :] - cz[None]) ** 2).sum(-1), axis=1)
    return labels, z, cz


@pytest.mark.parametrize("cluster_model", ["mean", "linear"])
def test_centre_statistics_are_those_of_their_members(cluster_model):
    rng = np.random.default_rng(17)
    X, y = smooth_problem(rng, 1500)
    model = GRNN(
        np.array([0.3, 0.5]), n_centres=25, kmeans_iter=200, cluster_model=cluster_model
    ).fit(X, y)
    labels, z, cz = member_statistics(model, X, y)
    for c in range(model.n_centres_):
        members = labels == c
        assert model.counts_[c] == members.sum()
        np.testing.assert_allclose(cz[c], z[members].mean(axis=0), atol=1e-12)
        np.testing.assert_allclose(model.target_mean_[c], y[members].mean(axis=0), rtol=1e-12)
        np.testing.assert_allclose(
            model.target_var_[c], y[members].var(axis=0), rtol=1e-9, atol=1e-15
        )
        if cluster_model == "linear":
            dz = z[members] - cz[c]
            dy = y[members] - y[members].mean(axis=0)
            np.testing.assert_allclose(
                model.input_var_[c], np.mean(np.sum(dz**2, axis=1)) / 2, rtol=1e-12
            )
            np.testing.assert_allclose(
                model.radius_[c], np.max(np.linalg.norm(dz, axis=1)), rtol=1e-12
            )
            np.testing.assert_allclose(
                model.target_cov_[c], dz.T @ dy / members.sum(), rtol=1e-9, atol=1e-15
            )
    if cluster_model == "mean":
        assert model.target_cov_ is None


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_linear_cluster_model_matches_direct_formula(dtype):
    rng = np.random.default_rng(18)
    X, y = smooth_problem(rng, 2000)
    X = np.vstack([X, np.repeat([[5.0, 5.0]], 3, axis=0)])  # a far group of duplicates: v_c = 0
    y = np.vstack([y, np.repeat([[1.0, -1.0]], 3, axis=0)])
    model = GRNN(np.array([0.3, 0.5]), n_centres=60, cluster_model="linear", dtype=dtype).fit(X, y)
    assert np.any(model.input_var_ == 0)
    Q = np.vstack([smooth_problem(rng, 30)[0], [[5.0, 5.0], [4.0, -6.0], [60.0, 0.0]]])
    pred = model.predict_full(Q)
    ref_mean, ref_std, ref_log_mass = naive_linear_clustered(model, Q)
    tol = 1e-10 if dtype == np.float64 else 1e-4
    np.testing.assert_allclose(pred.mean, ref_mean, rtol=tol, atol=tol)
    # std from moments: absolute precision about sqrt(eps) * rms(y - mean y)
    np.testing.assert_allclose(
        pred.std,
        ref_std,
        rtol=1e-6 if dtype == np.float64 else 1e-3,
        atol=1e-7 if dtype == np.float64 else 1e-3,
    )
    np.testing.assert_allclose(pred.log_mass, ref_log_mass, rtol=tol, atol=tol)
    assert pred.out_of_distribution[-1] and pred.out_of_distribution[-2]


def test_linear_cluster_model_is_closer_to_exact_than_mean_model():
    rng = np.random.default_rng(19)
    X, y = smooth_problem(rng, 6000)
    Q, _ = smooth_problem(rng, 500)
    exact = GRNN(0.3).fit(X, y).predict(Q)
    diffs = {
        cm: relative_rms_error(
            GRNN(0.3, n_centres=150, cluster_model=cm).fit(X, y).predict(Q), exact
        )
        for cm in ("mean", "linear")
    }
    assert diffs["linear"] < 0.05
    assert diffs["linear"] < diffs["mean"] / 2


def test_linear_cluster_model_far_query_is_finite_and_bounded():
    rng = np.random.default_rng(20)
    X, y = smooth_problem(rng, 3000)
    model = GRNN(0.3, n_centres=100, cluster_model="linear").fit(X, y)
    far = np.array([[1e3, 0.0], [0.0, -1e8], [1e200, 1e200]])
    pred = model.predict_full(far)
    assert np.all(np.isfinite(pred.mean)) and np.all(np.isfinite(pred.std))
    assert pred.out_of_distribution.all()
    # the trend is capped at a centre's radius: never beyond its members' range by more than
    # the trend across that radius
    bound = np.max(np.abs(model.target_mean_)) + np.max(
        model.radius_
        / np.where(model.input_var_ > 0, model.input_var_, 1.0)
        * np.linalg.norm(model.target_cov_, axis=1).max(axis=1)
    )
    assert np.all(np.abs(pred.mean) <= bound)


def test_clustered_is_reproducible_with_seed():
    rng = np.random.default_rng(11)
    X, y = smooth_problem(rng, 3000)
    a = GRNN(0.4, n_centres=100, seed=3).fit(X, y)
    b = GRNN(0.4, n_centres=100, seed=3).fit(X, y)
    c = GRNN(0.4, n_centres=100, seed=4).fit(X, y)
    np.testing.assert_array_equal(a.centres_, b.centres_)
    np.testing.assert_array_equal(a.predict(X[:50]), b.predict(X[:50]))
    assert a.centres_.shape != c.centres_.shape or not np.array_equal(a.centres_, c.centres_)


def test_clustered_with_fewer_distinct_points_than_centres():
    X = np.repeat(np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]), 20, axis=0)
    y = np.repeat(np.array([1.0, 2.0, 3.0]), 20)
    model = GRNN(0.3, n_centres=10).fit(X, y)
    assert model.n_centres_ == 3
    np.testing.assert_array_equal(np.sort(model.counts_), [20, 20, 20])
    np.testing.assert_allclose(
        model.predict(X[[0, 20, 40]]), GRNN(0.3).fit(X, y).predict(X[[0, 20, 40]]), rtol=1e-12
    )


def test_clustered_std_includes_within_centre_spread():
    """One centre holding targets 0 and 2: std 1 at the centre, as the exact GRNN gives."""
    X = np.array([[0.0], [1e-9]])
    y = np.array([0.0, 2.0])
    pred = GRNN(1.0, n_centres=1).fit(X, y).predict_full(np.array([[0.0]]))
    assert pred.mean[0] == pytest.approx(1.0)
    assert pred.std[0] == pytest.approx(1.0)


# ---------------------------------------------------------------------------- persistence
def npz_round_trip(arrays):
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    buf.seek(0)
    with np.load(buf, allow_pickle=False) as data:
        return {key: data[key] for key in data.files}


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(spread=0.5),
        dict(spread=np.array([0.3, 0.6, 0.9])),
        dict(spread=0.5, n_centres=50, dtype=np.float32),
        dict(spread=0.5, n_centres=50, cluster_model="linear"),
    ],
    ids=["exact", "aniso", "clustered32", "linear"],
)
def test_to_from_arrays_round_trip(kwargs):
    rng = np.random.default_rng(12)
    X, y, Q = random_problem(rng, k=2)
    model = GRNN(**kwargs).fit(X, y)
    loaded = GRNN.from_arrays(npz_round_trip(model.to_arrays()))
    a, b = model.predict_full(Q), loaded.predict_full(Q)
    for field in ("mean", "std", "log_mass", "out_of_distribution"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
    assert loaded.dtype == model.dtype and loaded.n_centres == model.n_centres
    assert loaded.cluster_model == model.cluster_model


def test_to_from_arrays_with_prefix_and_1d_targets():
    rng = np.random.default_rng(13)
    X, y, Q = random_problem(rng)
    model = GRNN(0.5).fit(X, y)
    arrays = model.to_arrays(prefix="grnn/")
    assert all(key.startswith("grnn/") for key in arrays)
    loaded = GRNN.from_arrays(arrays, prefix="grnn/")
    assert loaded.predict(Q).shape == (len(Q),)
    np.testing.assert_array_equal(loaded.predict(Q), model.predict(Q))


def corrupt(arrays, key, value):
    out = dict(arrays)
    out[key] = value
    return out


@pytest.mark.parametrize(
    "key,make,match",
    [
        ("centres", lambda a: a["centres"][:, :2], "columns"),
        ("spread", lambda a: -a["spread"], "positive"),
        ("counts", lambda a: a["counts"][:-1], "counts"),
        ("counts", lambda a: a["counts"].astype(float), "counts"),
        ("target_mean", lambda a: a["target_mean"][:-1], "target_mean"),
        ("target_var", lambda a: a["target_var"][:, :1], "target_var"),
        ("target_var", lambda a: -1.0 - a["target_var"], "non-negative"),
        ("x_offset", lambda a: np.full(3, np.nan), "NaN"),
        ("dtype", lambda a: np.array("float16"), "dtype"),
        ("schema_version", lambda a: np.array(99), "schema_version 99"),
        ("y_ndim", lambda a: np.array(1), "y_ndim"),
        ("batch_size", lambda a: np.array(0), "batch_size"),
    ],
)
def test_from_arrays_rejects_corrupt_fields(key, make, match):
    rng = np.random.default_rng(14)
    X, y, _ = random_problem(rng, k=2)
    arrays = GRNN(0.5).fit(X, y).to_arrays()
    with pytest.raises(ValueError, match=match):
        GRNN.from_arrays(corrupt(arrays, key, make(arrays)))


def test_from_arrays_rejects_corrupt_linear_fields():
    rng = np.random.default_rng(21)
    X, y, _ = random_problem(rng, k=2)
    arrays = GRNN(0.5, n_centres=20, cluster_model="linear").fit(X, y).to_arrays()
    with pytest.raises(ValueError, match="target_cov"):
        GRNN.from_arrays(corrupt(arrays, "target_cov", arrays["target_cov"][:, :2]))
    with pytest.raises(ValueError, match="input_var"):
        GRNN.from_arrays(corrupt(arrays, "input_var", -arrays["input_var"] - 1))
    with pytest.raises(ValueError, match="cluster_model"):
        GRNN.from_arrays(corrupt(arrays, "cluster_model", np.array("mean")))
    missing = dict(arrays)
    del missing["radius"]
    with pytest.raises(ValueError, match="missing field 'radius'"):
        GRNN.from_arrays(missing)


def test_from_arrays_reads_mean_square_of_earlier_files():
    rng = np.random.default_rng(22)
    X, y, Q = random_problem(rng, k=2)
    model = GRNN(0.5, n_centres=30).fit(X, y)
    arrays = model.to_arrays()
    arrays["target_mean_sq"] = arrays.pop("target_var") + arrays["target_mean"] ** 2
    loaded = GRNN.from_arrays(arrays)
    np.testing.assert_allclose(loaded.predict_full(Q).std, model.predict_full(Q).std, rtol=1e-9)


def test_from_arrays_names_a_missing_field():
    rng = np.random.default_rng(15)
    X, y, _ = random_problem(rng)
    arrays = GRNN(0.5).fit(X, y).to_arrays()
    del arrays["counts"]
    with pytest.raises(ValueError, match="missing field 'counts'"):
        GRNN.from_arrays(arrays)
