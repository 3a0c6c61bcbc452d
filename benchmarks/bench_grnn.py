"""GRNN benchmark against the PyPI peer pyGRNN: same predictions, speed, clustered-mode accuracy.

Problem: d = 4 inputs drawn from N(0, I), target sin(x0) + 0.5 cos(x1) x2 + 0.3 x3^2 plus white
noise (std 0.1), 20 000 training points, 2 000 held-out queries scored against the noise-free
function, one fixed spread for every model. Run: ``.venv/bin/python -m benchmarks grnn``.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable

import numpy as np

from road_id.identification.grnn import GRNN, relative_rms_error, select_spread

N_TRAIN = 20_000
N_QUERY = 2_000
D = 4
NOISE = 0.1
SPREAD = 0.25
# (n_centres, cluster_model, also in float32): the plain centres, then moment-matched ones
CLUSTERED = (
    (500, "mean", True),
    (2000, "mean", False),
    (8000, "mean", False),
    (500, "linear", True),
    (2000, "linear", True),
)
ROUNDS = 3


def truth(X: np.ndarray) -> np.ndarray:
    """Noise-free target function."""
    return np.sin(X[:, 0]) + 0.5 * np.cos(X[:, 1]) * X[:, 2] + 0.3 * X[:, 3] ** 2


def interleaved_best_times(
    fns: list[Callable[[], np.ndarray]], rounds: int
) -> tuple[list[float], list[np.ndarray]]:
    """Minimum wall time (s) of each function over ``rounds`` rounds, after one warm-up call each.

    The functions are timed in turn within each round, so a change in the machine's load
    (2 cores shared with other work) hits all of them alike; the warm-up keeps first-call
    costs (page faults of fresh large arrays, imports) out of the figures.
    """
    results = [fn() for fn in fns]
    best = [np.inf] * len(fns)
    for _ in range(rounds):
        for i, fn in enumerate(fns):
            start = time.perf_counter()
            results[i] = fn()
            best[i] = min(best[i], time.perf_counter() - start)
    return best, results


def main() -> None:
    """Fit every model on one problem and print the comparison table."""
    rng = np.random.default_rng(2024)
    X = rng.standard_normal((N_TRAIN, D))
    y = truth(X) + NOISE * rng.standard_normal(N_TRAIN)
    Q = rng.standard_normal((N_QUERY, D))
    yq = truth(Q)
    X_val = rng.standard_normal((N_QUERY, D))
    y_val = truth(X_val) + NOISE * rng.standard_normal(N_QUERY)

    cands = [0.15, 0.2, 0.25, 0.3, 0.4]
    best, scores = select_spread(lambda s: GRNN(s, dtype=np.float32), X, y, X_val, y_val, cands)
    print(
        f"problem: d={D}, n_train={N_TRAIN}, n_query={N_QUERY}, noise std {NOISE}; "
        f"fixed spread {SPREAD} (validation-set choice among {cands}: {best}; "
        + ", ".join(f"{s}: {v:.3f}" for s, v in scores.items())
        + ")"
    )

    from pyGRNN import GRNN as PyGRNN

    with np.errstate():  # pyGRNN's fit sets np.seterr globally
        peer = PyGRNN(sigma=SPREAD, calibration=None).fit(X, y)
    models: list[tuple[str, object, float | None, int]] = [("pyGRNN 0.1.2", peer, None, N_TRAIN)]
    for dtype in (np.float64, np.float32):
        for threads in (1, 2):
            models.append(
                (
                    f"exact {np.dtype(dtype).name}"
                    + (f" {threads} threads" if threads > 1 else ""),
                    GRNN(SPREAD, dtype=dtype, n_threads=threads).fit(X, y),
                    None,
                    N_TRAIN,
                )
            )
    for k, cluster_model, with_float32 in CLUSTERED:
        start = time.perf_counter()
        model = GRNN(SPREAD, n_centres=k, seed=0, cluster_model=cluster_model).fit(X, y)
        t_fit = time.perf_counter() - start
        models.append((f"clustered {k} {cluster_model} float64", model, t_fit, model.n_centres_))
        if with_float32:  # the same centres, computed in float32
            model32 = GRNN.from_arrays({**model.to_arrays(), "dtype": np.array("float32")})
            models.append(
                (f"clustered {k} {cluster_model} float32", model32, t_fit, model.n_centres_)
            )
    with warnings.catch_warnings(), np.errstate(divide="ignore", invalid="ignore"):
        warnings.simplefilter("ignore")  # pyGRNN's sklearn calls warn about deprecations
        times, preds = interleaved_best_times(
            [lambda m=m: m.predict(Q) for _, m, _, _ in models], rounds=ROUNDS
        )
    rows = [
        (name, t, p, t_fit, neurons)
        for (name, _, t_fit, neurons), t, p in zip(models, times, preds)
    ]
    t_peer, p_peer = times[0], preds[0]

    p64, p32 = rows[1][2], rows[3][2]
    rms_peer = np.sqrt(np.mean(p_peer**2))
    rel64 = np.max(np.abs(p64 - p_peer) / np.abs(p_peer))
    print(
        f"vs pyGRNN: exact float64 max relative difference {rel64:.2e} (elementwise, target "
        f"<= 1e-9); exact float32 max |difference| / rms "
        f"{np.max(np.abs(p32 - p_peer)) / rms_peer:.2e}"
    )
    err_exact = relative_rms_error(p64, yq)
    print(
        f"{'model':<31}{'predict s':>10}{'x pyGRNN':>10}{'rel RMS':>9}{'acc loss':>10}"
        f"{'ns/pt/q':>9}{'ns/neuron/q':>12}{'us/sample':>10}{'fit s':>7}"
    )
    for name, t, p, t_fit, neurons in rows:
        err = relative_rms_error(p, yq)
        loss = (
            "" if name.startswith(("pyGRNN", "exact")) else f"{(err - err_exact) / err_exact:+.1%}"
        )
        print(
            f"{name:<31}{t:>10.4f}{t_peer / t:>10.1f}{err:>9.4f}{loss:>10}"
            f"{t / (N_QUERY * N_TRAIN) * 1e9:>9.3f}{t / (N_QUERY * neurons) * 1e9:>12.3f}"
            f"{t / N_QUERY * 1e6:>10.2f}{'' if t_fit is None else f'{t_fit:.1f}':>7}"
        )
    print(
        "targets: exact >= 5x pyGRNN; clustered >= 50x pyGRNN at <= +10 % relative RMS error "
        "against the exact GRNN (accuracy loss column; errors scored against the noise-free truth)"
    )
    print(
        f"ns/pt/q = predict time per training point per query; us/sample = per query (one output "
        f"sample); timings: best of {ROUNDS} interleaved rounds after a warm-up, predict only, on "
        "this machine's 2 cores (shared: other load inflates all times; the ratios are measured "
        "side by side)"
    )


if __name__ == "__main__":
    main()
