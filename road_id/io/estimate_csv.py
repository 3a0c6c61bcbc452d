"""The CSV ``road-id identify`` writes: the identified profile; its truth and position if known."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from road_id.fleet.positions import Positions
from road_id.identification.profile import PROFILE_ARRAYS, ProfileEstimate
from road_id.io.profile_csv import SEPARABLE_COLUMN

ESTIMATE_COLUMNS = (*PROFILE_ARRAYS, SEPARABLE_COLUMN)
TRUTH_COLUMNS = ("truth_left_m", "truth_right_m", "truth_avg_m")
POSITION_COLUMNS = ("lat_deg", "lon_deg")
ROUTE_COLUMN = "route_m"


def write_estimate_csv(
    path: str | Path,
    est: ProfileEstimate,
    truth: np.ndarray | None = None,
    positions: Positions | None = None,
) -> Path:
    """Write the estimate's columns and, when known, its truth and its position.

    Columns :data:`ESTIMATE_COLUMNS` (m, s; ``tracks_separable`` 1 or 0 on every row, see
    road_id.io.profile_csv), with ``truth`` (len(est), 3) the band-limited
    :data:`TRUTH_COLUMNS`, and with ``positions`` that place at least one point
    :data:`POSITION_COLUMNS` (WGS 84 deg of the path at each distance) and, where a route placed
    them, ``route_m`` (m along the route). A point without a position has empty cells there.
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
    fmts = ["%.9g"] * len(cols)
    if truth is not None:
        names += TRUTH_COLUMNS
        cols += [truth[:, 0], truth[:, 1], truth[:, 2]]
        fmts += ["%.9g"] * 3
    n_plain = len(cols)
    if positions is not None and positions.placed.any():
        names += POSITION_COLUMNS
        cols += [positions.lat_deg, positions.lon_deg]
        fmts += ["%.9f", "%.9f"]  # 1e-9 deg: 0.1 mm
        if np.isfinite(positions.route_m).any():
            names.append(ROUTE_COLUMN)
            cols.append(positions.route_m)
            fmts.append("%.4f")
    text = []
    for i, (col, fmt) in enumerate(zip(cols, fmts)):
        cells = np.char.mod(fmt, np.asarray(col, dtype=float))
        if i >= n_plain:  # no position: an empty cell, as in drive CSVs
            cells = np.where(np.isfinite(col), cells, "")
        text.append(cells)
    p = Path(path)
    with open(p, "w", encoding="utf-8") as fh:
        fh.write(",".join(names) + "\n")
        if len(est):
            fh.write("\n".join(",".join(row) for row in zip(*text)) + "\n")
    return p
