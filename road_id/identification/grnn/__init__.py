"""General Regression Neural Network (GRNN), Nadaraya-Watson kernel regression, by job.

- ``regression``: the estimator (``GRNN``: fit, predict, its state) and ``GRNNPrediction``.
- ``kernel``: the batched log-sum-exp kernel sums behind ``GRNN.predict_full``.
- ``kmeans``: the clustered GRNN's centres (seeded k-means and each centre's summary).
- ``selection``: spread (model) selection on a validation set or by blocked cross-validation.
- ``arrays``: the fitted model as plain numpy arrays (model-file fields).
"""

from road_id.identification.grnn.arrays import SCHEMA_VERSION
from road_id.identification.grnn.checks import CLUSTER_MODELS
from road_id.identification.grnn.regression import (
    DEFAULT_MAX_BATCH_BYTES,
    DEFAULT_OOD_LOG_MASS,
    GRNN,
    GRNNPrediction,
)
from road_id.identification.grnn.selection import (
    contiguous_folds,
    relative_rms_error,
    select_spread,
    select_spread_blocked_cv,
)

__all__ = [
    "CLUSTER_MODELS",
    "DEFAULT_MAX_BATCH_BYTES",
    "DEFAULT_OOD_LOG_MASS",
    "GRNN",
    "GRNNPrediction",
    "SCHEMA_VERSION",
    "contiguous_folds",
    "relative_rms_error",
    "select_spread",
    "select_spread_blocked_cv",
]
