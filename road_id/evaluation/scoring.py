"""Score a profile estimate against the true road (band-limited, on the estimate's own grid)."""

from __future__ import annotations

import numpy as np

from road_id.evaluation.metrics import Score, score
from road_id.identification.dataset import band_truth
from road_id.identification.profile import ProfileEstimate
from road_id.model.road_truth import TRUTH_DX_M, front_tracks
from road_id.model.simulation import Drive

EDGE_TRIM_M = 30.0


def road_truth(drive: Drive, dx_m: float = TRUTH_DX_M) -> tuple[np.ndarray, np.ndarray]:
    """Return the true front tracks of a simulated drive (:func:`.road_truth.front_tracks`)."""
    return front_tracks(drive, dx_m)


def truth_on_estimate(
    est: ProfileEstimate, distance_m: np.ndarray, q_front: np.ndarray, band_m: tuple[float, float]
) -> np.ndarray:
    """Band-limited [left, right, avg] truth (len(est), 3) at the estimate's distances."""
    return band_truth(distance_m, q_front, est.distance_m, band_m)


def score_estimate(
    est: ProfileEstimate,
    distance_m: np.ndarray,
    q_front: np.ndarray,
    band_m: tuple[float, float],
    trim_m: float = EDGE_TRIM_M,
    raw: bool = False,
) -> dict[str, Score]:
    """Scores per track ('left', 'right', 'avg'), ignoring ``trim_m`` at both ends of the drive.

    ``raw=True`` scores against the unfiltered elevation (the paper's target) instead of the band.
    """
    if raw:
        truth = np.column_stack(
            [
                np.interp(est.distance_m, distance_m, q_front[:, 0]),
                np.interp(est.distance_m, distance_m, q_front[:, 1]),
            ]
        )
        truth = np.column_stack([truth, truth.mean(axis=1)])
    else:
        truth = truth_on_estimate(est, distance_m, q_front, band_m)
    keep = (est.distance_m >= distance_m[0] + trim_m) & (est.distance_m <= distance_m[-1] - trim_m)
    values = np.column_stack([est.left_m, est.right_m, est.avg_m])
    return {
        name: score(values[keep, j], truth[keep, j])
        for j, name in enumerate(("left", "right", "avg"))
    }
