"""Checks of a sampled axis (distance in m, or time in s): all finite, strictly increasing.

Shared by the profile CSV reader and the roughness indices, so that both refuse the same axes
with the same words; the caller names the offending sample (a file line, a sample index).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from road_id.errors import UserError


def check_increasing_axis(x: np.ndarray, name: str, where: Callable[[int], str]) -> None:
    """UserError at the first sample of the 1-D axis ``x`` that is not finite or not increasing.

    ``name`` is the axis (e.g. ``distance_m``); ``where(i)`` names sample ``i`` in the message
    (e.g. ``"profile.csv line 7"`` or ``"sample 40"``).
    """
    bad = np.flatnonzero(~np.isfinite(x))
    if bad.size:
        raise UserError(f"{where(int(bad[0]))}: {name} is missing or not finite")
    bad = np.flatnonzero(np.diff(x) <= 0.0)
    if bad.size:
        i = int(bad[0]) + 1
        raise UserError(
            f"{where(i)}: {name} {x[i]:.6g} does not increase (previous sample {x[i - 1]:.6g})"
        )
