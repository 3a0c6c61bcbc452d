"""Helpers on sampled series shared by every stage: runs of valid samples, distance, channels."""

from __future__ import annotations

import numpy as np

# Columns of a body-acceleration array: bounce, roll, pitch.
BODY_CHANNELS = ("z5''", "z6''", "z7''")


def body_channels(use_roll: bool) -> list[int]:
    """Columns of ``[z5'', z6'', z7'']`` an identifier uses: roll (1) only when it is measured."""
    return [0, 1, 2] if use_roll else [0, 2]


def runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Index ranges ``[start, stop)`` where ``mask`` is True, in order."""
    edges = np.diff(np.concatenate([[0], np.asarray(mask, dtype=np.int8), [0]]))
    return list(zip(np.flatnonzero(edges == 1).tolist(), np.flatnonzero(edges == -1).tolist()))


def bridge_nonfinite(time_s: np.ndarray, values: np.ndarray) -> np.ndarray:
    """``values`` with non-finite entries replaced by linear interpolation in time.

    Before the first and after the last finite value the nearest finite one is held; with no
    finite value at all the result is all zeros.
    """
    t = np.asarray(time_s, dtype=float)
    v = np.asarray(values, dtype=float)
    ok = np.isfinite(v) & np.isfinite(t)
    if ok.all():
        return v
    if not ok.any():
        return np.zeros_like(v)
    return np.where(ok, v, np.interp(t, t[ok], v[ok]))


def nonfinite_runs_s(time_s: np.ndarray, values: np.ndarray) -> tuple[int, float, float]:
    """Non-finite ``values``: (count, longest run in s of ``time_s``, start time of that run s)."""
    t = np.asarray(time_s, dtype=float)
    bad = ~np.isfinite(np.asarray(values, dtype=float))
    spans = [(float(t[min(b, t.size - 1)] - t[max(a - 1, 0)]), float(t[a])) for a, b in runs(bad)]
    longest = max(spans, default=(0.0, 0.0))
    return int(bad.sum()), longest[0], longest[1]


def trapezoid_distance(
    time_s: np.ndarray, speed_mps: np.ndarray, start_m: float = 0.0
) -> np.ndarray:
    """Distance travelled (m) at each sample by the trapezoidal rule, ``start_m`` at the first one.

    Non-finite speeds are bridged by interpolating the speed in time (:func:`bridge_nonfinite`):
    counting them as no motion would shift every later distance by what was driven meanwhile.
    The caller marks those samples invalid and warns (:func:`nonfinite_runs_s`).
    """
    t = np.asarray(time_s, dtype=float)
    u = bridge_nonfinite(t, speed_mps)
    steps = 0.5 * (u[1:] + u[:-1]) * np.diff(t)
    return start_m + np.concatenate([[0.0], np.cumsum(steps)])


LONG_GAP_PERIODS = 1000.0  # an interval this many periods long splits the stamps for the fit


def stamp_period_s(time_s: np.ndarray) -> float:
    """Return a stream's sampling period (s) measured from its stamps.

    The slope of a least-squares line through the stamps against their sample numbers. The
    numbers count the samples missing in a gap (an interval of about k periods is k steps), so
    dropped samples do not bias it, and the fit averages the stamps' jitter out where a median
    interval keeps it (0.2 ms of jitter at 400 Hz: a median over 2 s is off by about 0.5 %, the
    fit by 1e-5). NaN for fewer than two finite stamps; the stamps must increase.
    """
    t = np.asarray(time_s, dtype=float)
    t = t[np.isfinite(t)]
    if t.size < 2:
        return float("nan")
    dt = np.diff(t)
    period = float(np.median(dt))
    long = dt > LONG_GAP_PERIODS * period
    if long.any() and period > 0:
        # A gap of years (a wrong stamp) would swamp the fit: fit the longest run without one.
        edges = np.concatenate([[0], np.flatnonzero(long) + 1, [t.size]])
        a, b = max(zip(edges[:-1], edges[1:]), key=lambda e: e[1] - e[0])
        return stamp_period_s(t[a:b])
    for _ in range(2):  # the first fit sharpens the period that counts the missing samples
        k = np.concatenate([[0.0], np.cumsum(np.maximum(1.0, np.rint(dt / period)))])
        kc = k - k.mean()
        period = float(kc @ (t - t.mean()) / (kc @ kc))
    return period
