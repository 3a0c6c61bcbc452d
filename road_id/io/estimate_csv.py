"""The CSV ``road-id identify`` writes: the identified profile, and its truth when known."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from road_id.identification.profile import PROFILE_ARRAYS, ProfileEstimate
from road_id.io.profile_csv import SEPARABLE_COLUMN

ESTIMATE_COLUMNS = (*PROFILE_ARRAYS, SEPARABLE_COLUMN)
TRUTH_COLUMNS = ("truth_left_m", "truth_right_m", "truth_avg_m")


def write_estimate_csv(
    path: str | Path, est: ProfileEstimate, truth: np.ndarray | None = None
) -> Path:
    """Write the estimate's columns and, with ``truth`` (len(est), 3), the truth columns.

    Columns :data:`ESTIMATE_COLUMNS` (m, s; ``tracks_separable`` 1 or 0 on every row, see
    road_id.io.profile_csv) and the band-limited :data:`TRUTH_COLUMNS`.
    """
    names = list(ESTIMATE_COLUMNS)
    cols = [
        est.distance_m,
        est.time_s,
        est.left_m,
        est.right_m,
        est.avg_m,
        est.sigma_left_m,
        est.sigma_right_m,
        est.sigma_avg_m,
        np.full(len(est), 1.0 if est.tracks_separable else 0.0),
    ]
    if truth is not None:
        names += TRUTH_COLUMNS
        cols += [truth[:, 0], truth[:, 1], truth[:, 2]]
    p = Path(path)
    np.savetxt(
        p, np.column_stack(cols), delimiter=",", header=",".join(names), comments="", fmt="%.9g"
    )
    return p
