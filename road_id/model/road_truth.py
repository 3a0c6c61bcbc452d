"""The true road under a simulated drive's front tyres, read off its road profile."""

from __future__ import annotations

import numpy as np

from road_id.model.simulation import Drive
from road_id.series import trapezoid_distance

TRUTH_DX_M = 0.01  # spacing (m) the true road is read at


def front_tracks(drive: Drive, dx_m: float = TRUTH_DX_M) -> tuple[np.ndarray, np.ndarray]:
    """Return the true front tracks: distance (n,) (m) and [left, right] heights (n, 2) (m).

    Read off the road profile every ``dx_m`` of front-axle distance, the trapezoidal integral of
    the sampled speed (as the identifiers place their estimates), not taken at the drive's
    samples: a slow stream's samples lie too far apart to carry the band's short waves (100 Hz
    at 50 km/h: 0.14 m, and the 0.5-30 m band interpolated between them is off by about 4 % of
    its RMS). At the samples when the drive has no profile.
    """
    dist = trapezoid_distance(drive.time_s, drive.speed_mps)
    if drive.road is None:
        return dist, drive.q[:, :2]
    grid = np.arange(dist[0], dist[-1] + 1e-9, dx_m)
    # The drive's own distance at its samples maps the trapezoid onto the road (the same at a
    # steady speed; the simulator integrates a varying speed more finely).
    left, right = drive.road.at(drive.road_offset_m + np.interp(grid, dist, drive.distance_m))
    return grid, np.column_stack([left, right])
