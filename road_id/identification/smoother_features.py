"""Features of a model-based profile for the learned stage of ``grnn-smoother``.

The smoother's band-limited profile lies on a uniform distance grid (0.1 m). At each point of
it, per track, the learned stage sees four numbers:

* ``e / s``: the smoother's elevation divided by its trailing RMS over the last
  :data:`SCALE_WINDOW_M` (so the map does not depend on the road class);
* ``a = u^2 e'' / g``: the vertical acceleration (in g) a tyre needs to follow the estimated
  road at the speed ``u``, the curvature taken over +-:data:`CURVATURE_HALF_M`. Near or beyond
  1 g a tyre leaves the road, which the linear car model cannot describe;
* the RMS of ``a`` over +-:data:`LOCAL_RMS_HALF_M` (how hard the stretch is);
* the speed in units of :data:`SPEED_UNIT_MPS`;
* the tyre load ratio (load over static load) that the linear car would need to follow the
  estimated road (:mod:`road_id.identification.tyre_load`): of the front wheel at the point,
  of the rear wheel when it is at the point, and the least of each over
  +-:data:`LOAD_WINDOW_HALF_M`. Near or below 0 a real tyre leaves the road.

Besides the features, each point gets the *lift-off regime*: how much of the last
:data:`REGIME_WINDOW_M` of road had a tyre load below :data:`NEAR_ZERO_LOAD` (either wheel,
least over +-:data:`LOAD_WINDOW_HALF_M`), as a weight that ramps from 0 at
:data:`REGIME_FROM` of the window to 1 at :data:`REGIME_FULL`. Where it is 1 the road is
rough enough for the tyres to leave it routinely, and the lift-off stage of ``grnn-smoother``
takes over (docs/identifiers/grnn-smoother.md). ``low_load`` marks the points where the
linear car would need less than :data:`LOW_LOAD` of the static load: a tyre is probably in
the air there.

Every window is trailing or reaches at most :func:`lookahead_m` ahead (the rear wheel's load
needs a wheelbase of road beyond the point), so a stream that holds :func:`history_m` of
profile behind a point computes the same features as the whole record.
Features are computed per run of consecutive grid points; a hole starts a new run.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from road_id.identification.features import trailing_rms
from road_id.identification.tyre_load import MEMORY_MAX_M, TyreLoad

GRAVITY_MPS2 = 9.80665
SCALE_WINDOW_M = 50.0
SCALE_FLOOR_M = 1e-4
CURVATURE_HALF_M = 0.3
LOCAL_RMS_HALF_M = 2.0
SPEED_UNIT_MPS = 5.0
LOAD_WINDOW_HALF_M = 1.0
N_FEATURES = 8
N_PROFILE_FEATURES = 4  # the first four: the linear stage's inputs
NEAR_ZERO_LOAD = 0.2
LOW_LOAD = 0.1
REGIME_WINDOW_M = 50.0
REGIME_FROM = 0.4
REGIME_FULL = 0.5


def lookahead_m(wheelbase_m: float) -> float:
    """How far (m) beyond a point the features of a car with ``wheelbase_m`` look."""
    return max(CURVATURE_HALF_M + LOCAL_RMS_HALF_M, wheelbase_m + LOAD_WINDOW_HALF_M + 0.2)


def history_m(wheelbase_m: float) -> float:
    """How much profile (m) behind a point its features read."""
    load = MEMORY_MAX_M + wheelbase_m + LOAD_WINDOW_HALF_M + 0.2
    # The regime reads the loads of the last REGIME_WINDOW_M, each of which reads ``load``.
    regime = REGIME_WINDOW_M + load
    return max(SCALE_WINDOW_M + CURVATURE_HALF_M + LOCAL_RMS_HALF_M, regime)


@dataclass
class TrackFeatures:
    """Features of one track's profile and what goes with them.

    ``z`` (n, 8) the features, ``scale_m`` (n,) the scale its elevations were divided by (m),
    ``regime`` (n,) the lift-off regime weight in [0, 1], ``low_load`` (n,) the low-load flags.
    """

    z: np.ndarray
    scale_m: np.ndarray
    regime: np.ndarray
    low_load: np.ndarray


def grid_runs(distance_m: np.ndarray, dx_m: float) -> list[tuple[int, int]]:
    """Return [start, stop) index runs of consecutive grid points (spacing ``dx_m``)."""
    if distance_m.size == 0:
        return []
    step = np.diff(distance_m)
    joined = np.abs(step - dx_m) <= 0.01 * dx_m
    breaks = np.flatnonzero(~joined) + 1
    edges = np.concatenate([[0], breaks, [distance_m.size]])
    return [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:]) if b > a]


def _centred_mean(x: np.ndarray, half: int) -> np.ndarray:
    """Mean over +-half samples, the window clipped at the run's ends."""
    c = np.concatenate([[0.0], np.cumsum(x)])
    i = np.arange(x.size)
    lo, hi = np.clip(i - half, 0, x.size), np.clip(i + half + 1, 0, x.size)
    return (c[hi] - c[lo]) / (hi - lo)


def _window_min(x: np.ndarray, half: int) -> np.ndarray:
    """Least value over +-half samples, the window clipped at the run's ends."""
    padded = np.pad(x, half, mode="edge")
    return np.lib.stride_tricks.sliding_window_view(padded, 2 * half + 1).min(axis=1)


def _trailing_share(flags: np.ndarray, n: int) -> np.ndarray:
    """Share of True over the last ``n`` samples (fewer at the run's start)."""
    c = np.concatenate([[0.0], np.cumsum(flags.astype(float))])
    i = np.arange(flags.size)
    lo = np.clip(i - n + 1, 0, None)
    return (c[i + 1] - c[lo]) / (i + 1 - lo)


def track_features(
    elevation_m: np.ndarray,
    speed_mps: np.ndarray,
    distance_m: np.ndarray,
    dx_m: float,
    load: TyreLoad,
) -> TrackFeatures:
    """Features of one track's profile (m) on a grid of spacing ``dx_m`` (m), per run."""
    n = elevation_m.size
    z = np.zeros((n, N_FEATURES))
    scale = np.full(n, SCALE_FLOOR_M)
    k_curv = max(1, int(round(CURVATURE_HALF_M / dx_m)))
    k_rms = max(1, int(round(LOCAL_RMS_HALF_M / dx_m)))
    n_scale = max(1, int(round(SCALE_WINDOW_M / dx_m)))
    k_load = max(1, int(round(LOAD_WINDOW_HALF_M / dx_m)))
    k_base = int(round(load.wheelbase_m / dx_m))
    n_regime = max(1, int(round(REGIME_WINDOW_M / dx_m)))
    regime = np.zeros(n)
    low = np.zeros(n, dtype=bool)
    for a, b in grid_runs(distance_m, dx_m):
        e = elevation_m[a:b]
        s = trailing_rms(e, np.ones(e.size, dtype=bool), n_scale, SCALE_FLOOR_M)
        padded = np.pad(e, k_curv, mode="edge")
        curvature = (padded[2 * k_curv :] - 2.0 * e + padded[: -2 * k_curv]) / (k_curv * dx_m) ** 2
        u = speed_mps[a:b]
        acc_g = u**2 * curvature / GRAVITY_MPS2
        z[a:b, 0] = e / s
        z[a:b, 1] = acc_g
        z[a:b, 2] = np.sqrt(_centred_mean(acc_g**2, k_rms))
        z[a:b, 3] = u / SPEED_UNIT_MPS
        ratio = load.ratios(e, u, distance_m[a:b])
        rear_here = ratio[np.minimum(np.arange(b - a) + k_base, b - a - 1), 1]
        z[a:b, 4] = ratio[:, 0]
        z[a:b, 5] = rear_here
        z[a:b, 6] = _window_min(ratio[:, 0], k_load)
        z[a:b, 7] = _window_min(rear_here, k_load)
        least = np.minimum(z[a:b, 6], z[a:b, 7])
        share = _trailing_share(least < NEAR_ZERO_LOAD, n_regime)
        regime[a:b] = np.clip((share - REGIME_FROM) / (REGIME_FULL - REGIME_FROM), 0.0, 1.0)
        low[a:b] = np.minimum(ratio[:, 0], rear_here) < LOW_LOAD
        scale[a:b] = s
    return TrackFeatures(z=z, scale_m=scale, regime=regime, low_load=low)


def profile_tracks(use_roll: bool) -> list[str]:
    """Names of the profile columns the learned stage corrects: both tracks with roll."""
    return ["left_m", "right_m"] if use_roll else ["avg_m"]


def speed_at(time_s: np.ndarray, sample_time_s: np.ndarray, speed_mps: np.ndarray) -> np.ndarray:
    """Speed (m/s) at ``time_s``, interpolated from the samples (NaN speeds ignored)."""
    ok = np.isfinite(speed_mps)
    if not ok.any():
        return np.zeros_like(np.asarray(time_s, dtype=float))
    return np.interp(time_s, sample_time_s[ok], speed_mps[ok])


__all__ = [
    "N_FEATURES",
    "TrackFeatures",
    "grid_runs",
    "history_m",
    "lookahead_m",
    "profile_tracks",
    "speed_at",
    "track_features",
]
