"""Score an estimate against a drive's recorded front-track truth (drive CSV columns, bags)."""
from __future__ import annotations

import numpy as np

from road_id.evaluation.metrics import Score
from road_id.evaluation.scoring import score_estimate, truth_on_estimate
from road_id.identification.dataset import front_axle_distance
from road_id.identification.profile import ProfileEstimate
from road_id.signals import Measurements


def score_against_truth(est: ProfileEstimate, m: Measurements, truth_front: np.ndarray,
                        band_m: tuple[float, float]) -> tuple[np.ndarray, dict[str, Score]]:
    """Band-limited truth on the estimate's grid (len(est), 3) and the scores per track.

    ``truth_front`` (n, 2) holds the road under the front-left and front-right tyres (m) at the
    measurement samples; the distance axis is the front axle's, from the measured speed.
    """
    distance = front_axle_distance(m.time_s, m.speed_mps)
    return (truth_on_estimate(est, distance, truth_front, band_m),
            score_estimate(est, distance, truth_front, band_m))
