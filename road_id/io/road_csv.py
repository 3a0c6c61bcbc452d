"""A measured road profile CSV as a two-track road the simulators can drive."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from road_id.errors import UserError
from road_id.io.profile_csv import read_profile_csv
from road_id.model.road import TrackProfile, profile_from_samples


def read_road_csv(path: str | Path) -> TrackProfile:
    """Left and right tracks from ``distance_m`` and ``left_m,right_m`` (or one elevation column).

    A single column (``elevation_m`` or ``avg_m``) drives both tracks. Non-finite heights are an
    error naming the column: a simulator cannot drive over a hole in the road.
    """
    table = read_profile_csv(path)
    tracks = table.estimate_tracks()
    left = tracks.get("left", tracks.get("single", tracks.get("avg")))
    if left is None:
        raise UserError(f"{path}: no elevation column (left_m,right_m, elevation_m or avg_m)")
    right = tracks.get("right", left)
    for name, track in (("left", left), ("right", right)):
        bad = ~np.isfinite(track)
        if bad.any():
            raise UserError(
                f"{path}: {int(bad.sum())} non-finite {name} height(s), first at "
                f"{table.distance_m[int(np.argmax(bad))]:.3f} m"
            )
    try:
        return profile_from_samples(table.distance_m, left, right)
    except ValueError as exc:
        raise UserError(f"{path}: {exc}") from None
