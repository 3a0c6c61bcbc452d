"""Scoring an identified profile of a recorded drive that carries its true road."""

from __future__ import annotations

import numpy as np

from road_id.evaluation.metrics import Score
from road_id.evaluation.scoring import score_estimate, truth_on_estimate
from road_id.identification.dataset import front_axle_distance
from road_id.identification.profile import ProfileEstimate
from road_id.signals import Measurements


def score_against_truth(
    est: ProfileEstimate, m: Measurements, truth_front: np.ndarray, band_m: tuple[float, float]
) -> tuple[np.ndarray, dict[str, Score]]:
    """Band-limited truth at the estimate's points (len(est), 3) and the scores per track.

    ``truth_front`` (n, 2) holds the left and right road heights (m) under the front tyres at the
    measurement samples. Without separated tracks only the axle average is scored.
    """
    dist = front_axle_distance(m.time_s, m.speed_mps)
    truth = truth_on_estimate(est, dist, truth_front, band_m)
    try:
        scores = score_estimate(est, dist, truth_front, band_m)
    except ValueError:
        scores = {}
    if not est.tracks_separable:
        scores = {"avg": scores["avg"]} if "avg" in scores else {}
    return truth, scores
