"""A profile sampled at increasing route distances -> a uniform route grid, holes kept empty."""

from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicSpline

MAX_STEP_RATIO = 1.5  # a step of the estimate longer than this many median steps is a hole


def onto_grid(grid: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Put a profile sampled at increasing ``x`` (m) onto ``grid`` (m) by a cubic spline.

    A spline per run of finite samples no more than ``MAX_STEP_RATIO`` median steps apart
    (linear for a run of under four); grid points outside every run are NaN. Not linear
    interpolation: halfway between samples 0.1 m apart it attenuates a 1 m wave by 3 % (the
    sinc^2 of linear interpolation), a 2 m one by 1 %, the waves the IRI's quarter car reads
    most; the fleet's HRI read 0.7 % low for it on an 80 km/h pass (0.1 % with the spline).
    """
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    out = np.full(grid.shape, np.nan)
    ok = np.isfinite(y)
    if ok.sum() < 2:
        return out
    x, y = x[ok], y[ok]
    step = np.diff(x)
    breaks = np.flatnonzero(step > MAX_STEP_RATIO * np.median(step)) + 1
    for xs, ys in zip(np.split(x, breaks), np.split(y, breaks)):
        sel = (grid >= xs[0]) & (grid <= xs[-1])
        if xs.size >= 4:
            out[sel] = CubicSpline(xs, ys)(grid[sel])
        elif xs.size >= 2:
            out[sel] = np.interp(grid[sel], xs, ys)
    return out
