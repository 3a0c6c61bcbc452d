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


def trapezoid_distance(
    time_s: np.ndarray, speed_mps: np.ndarray, start_m: float = 0.0
) -> np.ndarray:
    """Distance travelled (m) at each sample by the trapezoidal rule, ``start_m`` at the first one.

    Non-finite speeds count as no motion (the caller marks those samples invalid).
    """
    t = np.asarray(time_s, dtype=float)
    u = np.asarray(speed_mps, dtype=float)
    u = np.where(np.isfinite(u), u, 0.0)
    steps = 0.5 * (u[1:] + u[:-1]) * np.diff(t)
    return start_m + np.concatenate([[0.0], np.cumsum(steps)])
