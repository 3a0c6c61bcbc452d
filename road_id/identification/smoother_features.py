"""Features of a model-based profile for the learned stage of ``grnn-smoother``.

The smoother's band-limited profile lies on a uniform distance grid (0.1 m). At each point of
it, per track, the learned stage sees four numbers:

* ``e / s``: the smoother's elevation divided by its trailing RMS over the last
  :data:`SCALE_WINDOW_M` (so the map does not depend on the road class);
* ``a = u^2 e'' / g``: the vertical acceleration (in g) a tyre needs to follow the estimated
  road at the speed ``u``, the curvature taken over +-:data:`CURVATURE_HALF_M`. Near or beyond
  1 g a tyre leaves the road, which the linear car model cannot describe;
* the RMS of ``a`` over +-:data:`LOCAL_RMS_HALF_M` (how hard the stretch is);
* the speed in units of :data:`SPEED_UNIT_MPS`.

Every window is trailing or reaches at most :data:`LOOKAHEAD_M` ahead, so a stream that holds
:data:`HISTORY_M` of profile behind a point computes the same features as the whole record.
Features are computed per run of consecutive grid points; a hole starts a new run.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from road_id.identification.features import trailing_rms

GRAVITY_MPS2 = 9.80665
SCALE_WINDOW_M = 50.0
SCALE_FLOOR_M = 1e-4
CURVATURE_HALF_M = 0.3
LOCAL_RMS_HALF_M = 2.0
SPEED_UNIT_MPS = 5.0
LOOKAHEAD_M = CURVATURE_HALF_M + LOCAL_RMS_HALF_M
HISTORY_M = SCALE_WINDOW_M + CURVATURE_HALF_M + LOCAL_RMS_HALF_M
N_FEATURES = 4


@dataclass
class TrackFeatures:
    """Features (n, 4) of one track's profile and the scale (n,) its elevations were divided by."""

    z: np.ndarray
    scale_m: np.ndarray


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


def track_features(
    elevation_m: np.ndarray, speed_mps: np.ndarray, distance_m: np.ndarray, dx_m: float
) -> TrackFeatures:
    """Features of one track's profile (m) on a grid of spacing ``dx_m`` (m), per run."""
    n = elevation_m.size
    z = np.zeros((n, N_FEATURES))
    scale = np.full(n, SCALE_FLOOR_M)
    k_curv = max(1, int(round(CURVATURE_HALF_M / dx_m)))
    k_rms = max(1, int(round(LOCAL_RMS_HALF_M / dx_m)))
    n_scale = max(1, int(round(SCALE_WINDOW_M / dx_m)))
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
        scale[a:b] = s
    return TrackFeatures(z=z, scale_m=scale)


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
    "HISTORY_M",
    "LOOKAHEAD_M",
    "N_FEATURES",
    "TrackFeatures",
    "grid_runs",
    "profile_tracks",
    "speed_at",
    "track_features",
]
