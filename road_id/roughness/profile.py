"""Profile input of the roughness indices: checks, a uniform grid, the stretches of valid data.

A profile is elevations z (m, up) of one or more tracks sampled along the travelled distance
x (m, forward). Irregular spacing is resampled to a uniform grid (linear interpolation) with a
:class:`RoughnessWarning`; missing elevations (NaN or inf) stay missing.
"""
from __future__ import annotations

import math
import warnings
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from road_id.axis import check_increasing_axis
from road_id.errors import UserError

_REGULAR_SPACING_RTOL = 1e-3


class RoughnessWarning(UserWarning):
    """The profile was repaired (resampled) or partly excluded (missing data) before use."""


@dataclass(frozen=True)
class UniformProfile:
    """Tracks on one uniform grid: distances x (m), spacing dx (m), elevations per track (m)."""

    x: np.ndarray
    dx: float
    tracks: dict[str, np.ndarray]
    resampled: bool


def as_1d(values: object, name: str) -> np.ndarray:
    """``values`` as a 1-D float array; UserError naming ``name`` otherwise."""
    try:
        arr = np.asarray(values, dtype=float)
    except (TypeError, ValueError) as exc:
        raise UserError(f"{name} must be numbers: {exc}") from None
    if arr.ndim != 1:
        raise UserError(f"{name} must be a 1-D array, got shape {arr.shape}")
    return arr


def uniform_profile(distance_m: object, tracks: Mapping[str, object],
                    min_length_m: float) -> UniformProfile:
    """Check the distance axis and put all tracks on one uniform grid (resampled, warning)."""
    x = as_1d(distance_m, "distance_m")
    ys = {name: as_1d(y, f"elevation of track {name!r}") for name, y in tracks.items()}
    for name, y in ys.items():
        if y.size != x.size:
            raise UserError(f"track {name!r} has {y.size} elevations but distance_m has "
                            f"{x.size} samples")
    if x.size < 2:
        raise UserError(f"a profile needs at least 2 samples, got {x.size}")
    check_increasing_axis(x, "distance_m", lambda i: f"sample {i}")
    steps = np.diff(x)
    length = x[-1] - x[0]
    if length < min_length_m - 1e-9:
        raise UserError(f"the profile is {length:.3f} m long; IRI needs at least "
                        f"{min_length_m:g} m (the ASTM E1926 start-up uses the slope over "
                        f"the first 11 m)")
    dx = float(np.median(steps))
    if np.all(np.abs(steps - dx) <= _REGULAR_SPACING_RTOL * dx):
        return UniformProfile(x=x, dx=float(length / (x.size - 1)), tracks=ys, resampled=False)
    n = int(math.floor(length / dx + 1e-9)) + 1
    grid = x[0] + dx * np.arange(n)
    warnings.warn(
        f"irregular sample spacing (from {steps.min():.6g} to {steps.max():.6g} m): resampled by "
        f"linear interpolation to a uniform spacing of {dx:.6g} m ({n} samples)",
        RoughnessWarning, stacklevel=3)
    # np.interp turns an interval next to a missing sample into a missing sample, as it should.
    return UniformProfile(x=grid, dx=dx, tracks={k: np.interp(grid, x, y) for k, y in ys.items()},
                          resampled=True)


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
    """The index ranges as distance ranges ``"a-b m, ..."``, at most ``limit`` of them."""
    parts = [f"{x[a]:.2f}-{x[b]:.2f} m" for a, b in ranges[:limit]]
    if len(ranges) > limit:
        parts.append(f"and {len(ranges) - limit} more")
    return ", ".join(parts)


def warn_missing(x: np.ndarray, y: np.ndarray, label: str) -> None:
    """A RoughnessWarning naming the stretches where ``y`` is NaN or inf."""
    missing = runs(~np.isfinite(y))
    if missing:
        warnings.warn(f"{label}: elevation missing (NaN/inf) at "
                      f"{describe_ranges(x, missing)}; these stretches are excluded from "
                      f"the segments they fall in", RoughnessWarning, stacklevel=3)
