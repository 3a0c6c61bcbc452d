"""Profile input of the roughness indices: checks, a uniform grid, the stretches of valid data.

A profile is elevations z (m, up) of one or more tracks sampled along the travelled distance
x (m, forward). Irregular spacing is resampled to a uniform grid (linear interpolation) with a
:class:`RoughnessWarning`; missing elevations (NaN or inf) stay missing, and so does a hole in
the distance axis (a step of more than two spacings): a gap is a gap.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from road_id.axis import check_increasing_axis
from road_id.errors import UserError

#: A step up to this many times the median spacing (one missing sample) is bridged by the
#: resampling; a longer step is a hole, left without profile.
MAX_BRIDGED_STEPS = 2.0
_REGULAR_SPACING_RTOL = 1e-3
# Samples within this fraction of a spacing of a grid point count as on the grid.
_ON_GRID_TOL = 1e-2
# A hole may grow the grid to this many times the samples measured (or this many samples).
_MAX_GRID_GROWTH = 100
_MAX_GRID_SAMPLES = 10_000_000


class RoughnessWarning(UserWarning):
    """The profile was repaired (resampled) or partly excluded (missing data) before use."""


@dataclass(frozen=True)
class UniformProfile:
    """Tracks on one uniform grid: distances x (m), spacing dx (m), elevations per track (m).

    ``hole``: grid points inside a hole of the distance axis (None when there is none).
    """

    x: np.ndarray
    dx: float
    tracks: dict[str, np.ndarray]
    resampled: bool
    hole: np.ndarray | None = None


def as_1d(values: object, name: str) -> np.ndarray:
    """``values`` as a 1-D float array; UserError naming ``name`` otherwise."""
    try:
        arr = np.asarray(values, dtype=float)
    except (TypeError, ValueError) as exc:
        raise UserError(f"{name} must be numbers: {exc}") from None
    if arr.ndim != 1:
        raise UserError(f"{name} must be a 1-D array, got shape {arr.shape}")
    return arr


def uniform_profile(
    distance_m: object, tracks: Mapping[str, object], min_length_m: float
) -> UniformProfile:
    """Check the distance axis and put all tracks on one uniform grid.

    The spacing is the median step. A hole (a step longer than ``MAX_BRIDGED_STEPS`` times
    the spacing) stays a hole: the grid points inside it are missing (NaN), never
    interpolated, with a :class:`RoughnessWarning` naming it. Irregular spacing elsewhere is
    resampled by linear interpolation, with a warning.
    """
    x = as_1d(distance_m, "distance_m")
    ys = {name: as_1d(y, f"elevation of track {name!r}") for name, y in tracks.items()}
    for name, y in ys.items():
        if y.size != x.size:
            raise UserError(
                f"track {name!r} has {y.size} elevations but distance_m has {x.size} samples"
            )
    if x.size < 2:
        raise UserError(f"a profile needs at least 2 samples, got {x.size}")
    check_increasing_axis(x, "distance_m", lambda i: f"sample {i}")
    steps = np.diff(x)
    length = x[-1] - x[0]
    if length < min_length_m - 1e-9:
        raise UserError(
            f"the profile is {length:.3f} m long; IRI needs at least "
            f"{min_length_m:g} m (the ASTM E1926 start-up uses the slope over "
            f"the first 11 m)"
        )
    dx = float(np.median(steps))
    hole = steps > MAX_BRIDGED_STEPS * dx * (1.0 + _REGULAR_SPACING_RTOL)
    regular = bool(np.all(np.abs(steps[~hole] - dx) <= _REGULAR_SPACING_RTOL * dx))
    if regular and not hole.any():
        return UniformProfile(x=x, dx=float(length / (x.size - 1)), tracks=ys, resampled=False)
    n = int(math.floor(length / dx + 1e-9)) + 1
    if n > max(_MAX_GRID_GROWTH * x.size, _MAX_GRID_SAMPLES):
        i = int(np.argmax(steps))
        raise UserError(
            f"distance_m jumps from {x[i]:.6g} to {x[i + 1]:.6g} m: the profile "
            f"spans {length:.6g} m at {dx:.6g} m spacing ({n} grid samples for "
            f"{x.size} measured); split it at the hole"
        )
    grid = x[0] + dx * np.arange(n)
    placed = _grid_index(x, dx) if regular else None
    index = None
    if placed is not None:  # samples on one grid with holes between: placed, not resampled
        index, dx = placed
        grid = x[0] + dx * np.arange(int(index[-1]) + 1)
        out = {k: np.full(grid.size, np.nan) for k in ys}
        for k, y in ys.items():
            out[k][index] = y
        inside = np.ones(grid.size, dtype=bool)
        inside[index] = False
    else:
        warnings.warn(
            f"irregular sample spacing (from {steps[~hole].min():.6g} to "
            f"{steps[~hole].max():.6g} m): resampled by linear interpolation to a uniform "
            f"spacing of {dx:.6g} m ({n} samples)",
            RoughnessWarning,
            stacklevel=3,
        )
        # np.interp turns an interval next to a missing sample into a missing sample.
        out = {k: np.interp(grid, x, y) for k, y in ys.items()}
        tol = _REGULAR_SPACING_RTOL * dx
        inside = np.zeros(grid.size, dtype=bool)
        for i in np.flatnonzero(hole):
            inside |= (grid > x[i] + tol) & (grid < x[i + 1] - tol)
        for y in out.values():
            y[inside] = np.nan
    if hole.any():
        _warn_holes(x, np.flatnonzero(hole))
    return UniformProfile(
        x=grid, dx=dx, tracks=out, resampled=index is None, hole=inside if hole.any() else None
    )


def _grid_index(x: np.ndarray, dx: float) -> tuple[np.ndarray, float] | None:
    """(grid index of each sample, spacing) when all lie on one grid ``x[0] + k dx``, or None.

    The spacing is refined from the whole length first, so that the rounding of written
    distances does not accumulate.
    """
    index = np.rint((x - x[0]) / dx)
    if index[-1] > 0:
        dx = float((x[-1] - x[0]) / index[-1])
        index = np.rint((x - x[0]) / dx)
    if np.any(np.abs((x - x[0]) / dx - index) > _ON_GRID_TOL) or np.any(np.diff(index) < 1):
        return None
    return index.astype(np.intp), dx


def _warn_holes(x: np.ndarray, starts: np.ndarray) -> None:
    """One RoughnessWarning naming the holes (steps ``x[i] .. x[i+1]``) of the profile."""
    parts = [f"{x[i]:.2f}-{x[i + 1]:.2f} m" for i in starts[:8]]
    if starts.size > 8:
        parts.append(f"and {starts.size - 8} more")
    total = float(np.sum(x[starts + 1] - x[starts]))
    warnings.warn(
        f"distance_m jumps over {starts.size} hole(s) ({total:.2f} m): "
        f"{', '.join(parts)}; no profile there (nothing is interpolated across): "
        f"segments across a hole count it as missing and the quarter car restarts "
        f"after it",
        RoughnessWarning,
        stacklevel=4,
    )


def runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Inclusive index ranges ``(first, last)`` of the stretches where ``mask`` is true."""
    ok = np.concatenate(([False], mask, [False])).astype(np.int8)
    edges = np.diff(ok)
    starts = np.flatnonzero(edges == 1)
    stops = np.flatnonzero(edges == -1) - 1
    return list(zip(starts.tolist(), stops.tolist()))


def finite_runs(y: np.ndarray) -> list[tuple[int, int]]:
    """Inclusive index ranges of the stretches where ``y`` is finite."""
    return runs(np.isfinite(y))


def describe_ranges(x: np.ndarray, ranges: list[tuple[int, int]], limit: int = 8) -> str:
    """Format index ranges as distance ranges ``"a-b m, ..."``, at most ``limit`` of them."""
    parts = [f"{x[a]:.2f}-{x[b]:.2f} m" for a, b in ranges[:limit]]
    if len(ranges) > limit:
        parts.append(f"and {len(ranges) - limit} more")
    return ", ".join(parts)


def warn_missing(x: np.ndarray, y: np.ndarray, label: str, hole: np.ndarray | None = None) -> None:
    """Build a RoughnessWarning for the stretches where ``y`` is NaN or inf (holes not counted)."""
    bad = ~np.isfinite(y)
    if hole is not None:
        bad &= ~hole
    missing = runs(bad)
    if missing:
        warnings.warn(
            f"{label}: elevation missing (NaN/inf) at "
            f"{describe_ranges(x, missing)}; these stretches are excluded from "
            f"the segments they fall in",
            RoughnessWarning,
            stacklevel=3,
        )
