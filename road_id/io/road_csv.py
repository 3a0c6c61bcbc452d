"""A measured road to drive on: a profile CSV as a :class:`~road_id.model.road.TrackProfile`.

One loader for every simulator front end (``road-id simulate --road-csv`` does the same steps):
``distance_m`` plus ``elevation_m`` (one track for both wheels), ``left_m``/``right_m``, or
``avg_m`` alone (used for both tracks). Every problem is a one-line :class:`UserError`.
"""

from __future__ import annotations

from pathlib import Path

from road_id.errors import UserError
from road_id.io.profile_csv import read_profile_csv
from road_id.model.road import TrackProfile, profile_from_samples


def read_track_profile(path: str | Path) -> TrackProfile:
    """The two wheel tracks of a profile CSV on its uniform grid (m).

    Raises:
        UserError: unreadable file, no profile column, NaN elevations, distances not increasing.
    """
    table = read_profile_csv(path)
    tracks = table.estimate_tracks()
    left = tracks.get("left", tracks.get("single", tracks.get("avg")))
    right = tracks.get("right", left)
    try:
        return profile_from_samples(table.distance_m, left, right)
    except ValueError as exc:
        raise UserError(f"{path}: {exc}") from None
