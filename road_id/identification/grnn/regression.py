"""General Regression Neural Network (GRNN): Nadaraya-Watson kernel regression.

The prediction for a query x is the kernel-weighted mean of the training targets

    mean(x) = sum_c n_c K(x, c) ybar_c / sum_c n_c K(x, c),
    K(x, c) = exp(-sum_j (x_j - c_j)^2 / (2 spread_j^2)),

with one "neuron" c per training point (exact GRNN, n_c = 1, ybar_c = y_c) or one per
k-means centre (clustered GRNN, n_c = members of the centre, ybar_c = their mean target;
``cluster_model="linear"`` refines each centre into a moment-matched blob, see ``GRNN``).
``spread`` is the kernel's standard deviation in input units, the same definition as
pyGRNN's ``sigma`` (sklearn's RBF ``length_scale``). MATLAB's ``newgrnn(spread)`` differs:
its weight is 0.5 at distance ``spread``, i.e. its spread equals sqrt(2 ln 2) = 1.177 of ours.

Computation (``predict_full``, see ``grnn.kernel``): queries are scaled by the spread and
processed in batches of one matrix product each, in log-sum-exp form so that nothing
overflows; far queries go to a float64 path with the exact per-query maximum subtracted.

Non-finite query rows are not computed: ``predict_full`` returns for them the mean of all
training targets, an infinite std, log_mass = -inf and marks them out_of_distribution and
``invalid_input`` (``predict`` returns the same mean; use ``predict_full`` to see the mask).
Outputs are float64 whatever the compute dtype.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from road_id.identification.grnn.arrays import GRNNFields, arrays_to_fields, fields_to_arrays
from road_id.identification.grnn.checks import (
    CLUSTER_MODELS,
    as_2d_float,
    check_dtype,
    check_finite,
    check_spread,
    is_int,
    spread_vector,
)
from road_id.identification.grnn.kernel import KernelSums
from road_id.identification.grnn.kmeans import summarise_centres

#: Default out-of-distribution threshold on log(sum_c n_c K(x, c)): a summed kernel weight
#: below 1e-3 means no training point within about 3.7 spreads (in the kernel metric) of the
#: query, so the prediction is an extrapolation from distant data.
DEFAULT_OOD_LOG_MASS = float(np.log(1e-3))

#: Default cap on the bytes of the per-batch weight buffer (see ``grnn.kernel``): small
#: enough to stay in a core's L2 cache, and below the size at which allocations go straight
#: to fresh pages (re-faulting fresh pages on every call is slow in a VM).
DEFAULT_MAX_BATCH_BYTES = 2**20


@dataclass(frozen=True)
class GRNNPrediction:
    """Full GRNN prediction for m queries; k outputs (arrays are (m,) when y was 1-D).

    mean: kernel-weighted mean of the targets, (m,) or (m, k), target units.
    std: kernel-weighted standard deviation of the targets around ``mean`` (predictive
        uncertainty; includes the spread of targets within each clustered centre), same shape.
    log_mass: natural log of the summed kernel weight sum_c n_c K(x, c), (m,); the summed
        weight is roughly the number of training points within a spread of the query.
    out_of_distribution: (m,) bool, log_mass below the model's ``ood_log_mass`` or invalid input.
    invalid_input: (m,) bool, the query row had a NaN or Inf (its mean is the training mean).
    """

    mean: np.ndarray
    std: np.ndarray
    log_mass: np.ndarray
    out_of_distribution: np.ndarray
    invalid_input: np.ndarray


class GRNN:
    """Nadaraya-Watson kernel regression with a Gaussian kernel, exact or clustered.

    Args:
        spread: kernel standard deviation in input units; a scalar (isotropic) or one value per
            input dimension (anisotropic). Must be positive and finite.
        dtype: compute dtype of the kernel matrix, ``np.float64`` or ``np.float32``.
        n_centres: None for the exact GRNN (every training point a neuron); an int for the
            clustered GRNN with that many k-means centres (k-means on the spread-scaled inputs;
            empty clusters are dropped; n_centres >= n_train is the exact GRNN).
        batch_size: maximum number of queries per batch.
        ood_log_mass: queries whose log summed kernel weight is below this are flagged
            out_of_distribution (default log(1e-3)); -inf disables the flag.
        seed: seed of the k-means initialisation (clustered mode).
        max_batch_bytes: cap on the per-batch weight buffer; reduces the rows per batch when
            ``batch_size * n_centres * itemsize`` would exceed it.
        kmeans_iter: maximum Lloyd iterations of the clustered mode's k-means.
        cluster_model: how a centre stands for its members (clustered mode only).
            "mean" (the classic clustered GRNN): a point of weight n_c at the members' mean
            input, carrying their mean target and target variance; weight n_c K(x, c).
            "linear": a moment-matched Gaussian blob, far closer to the exact GRNN for the same
            number of centres. The members' input variance v_c (per dimension, in spreads^2)
            widens the kernel to n_c t_c^(-d/2) exp(-|z - c|^2 / (2 t_c)), t_c = 1 + v_c (the
            exact sum over a Gaussian cloud of members), and the centre's target follows the
            members' linear trend g_c = cov_c(z, y) / v_c evaluated at the kernel-weighted member
            position: ybar_c + g_c . s, s = (v_c / t_c)(z - c), with |s| capped at the centre's
            radius R_c (its farthest member), so that far from the data the prediction is the
            trend's value at the edge of the dominating centre, within reach of its members.
            The predictive std of both models uses the centres' mean targets and variances.
        n_threads: threads sharing the query batches in predict (numpy and the one-thread BLAS
            calls release the GIL). 1 by default: on a machine shared with other processes a
            second thread mostly competes with them.
    """

    def __init__(
        self,
        spread: float | np.ndarray = 1.0,
        *,
        dtype: type = np.float64,
        n_centres: int | None = None,
        batch_size: int = 2048,
        ood_log_mass: float = DEFAULT_OOD_LOG_MASS,
        seed: int = 0,
        max_batch_bytes: int = DEFAULT_MAX_BATCH_BYTES,
        kmeans_iter: int = 10,
        cluster_model: str = "mean",
        n_threads: int = 1,
    ) -> None:
        self.spread = check_spread(spread)
        if not is_int(n_threads) or n_threads < 1:
            raise ValueError(f"n_threads must be a positive int, got {n_threads!r}")
        self.n_threads = int(n_threads)
        if cluster_model not in CLUSTER_MODELS:
            raise ValueError(
                f"cluster_model must be one of {CLUSTER_MODELS}, got {cluster_model!r}"
            )
        self.cluster_model = cluster_model
        self.dtype = check_dtype(dtype)
        if n_centres is not None and (not is_int(n_centres) or n_centres < 1):
            raise ValueError(f"n_centres must be None or a positive int, got {n_centres!r}")
        self.n_centres = None if n_centres is None else int(n_centres)
        if not is_int(batch_size) or batch_size < 1:
            raise ValueError(f"batch_size must be a positive int, got {batch_size!r}")
        self.batch_size = int(batch_size)
        ood = float(ood_log_mass)
        if np.isnan(ood) or ood == np.inf:
            raise ValueError(f"ood_log_mass must be a finite float or -inf, got {ood_log_mass!r}")
        self.ood_log_mass = ood
        if not is_int(seed):
            raise ValueError(f"seed must be an int, got {seed!r}")
        self.seed = int(seed)
        if not is_int(max_batch_bytes) or max_batch_bytes < 1:
            raise ValueError(f"max_batch_bytes must be a positive int, got {max_batch_bytes!r}")
        self.max_batch_bytes = int(max_batch_bytes)
        if not is_int(kmeans_iter) or kmeans_iter < 1:
            raise ValueError(f"kmeans_iter must be a positive int, got {kmeans_iter!r}")
        self.kmeans_iter = int(kmeans_iter)
        self._fitted = False

    # ------------------------------------------------------------------ fitting
    def fit(self, X: np.ndarray, y: np.ndarray) -> GRNN:
        """Store the training set (exact) or its k-means summary (clustered).

        X: (n, d) inputs; y: (n,) or (n, k) targets. Both finite (ValueError otherwise).
        """
        X = as_2d_float(X, "X")
        n, d = X.shape
        y_arr = np.asarray(y, dtype=np.float64)
        if y_arr.ndim not in (1, 2) or y_arr.shape[0] != n:
            raise ValueError(f"y must have shape ({n},) or ({n}, k) to match X, got {y_arr.shape}")
        Y = y_arr.reshape(n, -1)
        if Y.shape[1] < 1:
            raise ValueError("y must have at least one output column")
        check_finite(X, "X")
        check_finite(Y, "y")
        spread = spread_vector(self.spread, d)
        x_offset = X.mean(axis=0)
        Z = (X - x_offset) / spread
        if not np.all(np.isfinite(np.einsum("ij,ij->i", Z, Z))):
            raise ValueError("X is too large relative to spread (scaled squared norms overflow)")
        linear = None
        if self.n_centres is None or self.n_centres >= n:
            centres_z, counts = Z, np.ones(n, dtype=np.int64)
            t_mean, t_var = Y, np.zeros_like(Y)
        else:
            summary = summarise_centres(
                Z,
                Y,
                self.n_centres,
                self.seed,
                self.kmeans_iter,
                linear=self.cluster_model == "linear",
            )
            centres_z, counts = summary.centres_z, summary.counts
            t_mean, t_var, linear = summary.target_mean, summary.target_var, summary.linear
        self._set_state(
            spread=spread,
            x_offset=x_offset,
            centres=centres_z * spread + x_offset,
            counts=counts,
            target_mean=t_mean,
            target_var=t_var,
            y_ndim=y_arr.ndim,
            linear=linear,
        )
        return self

    def _set_state(
        self,
        *,
        spread: np.ndarray,
        x_offset: np.ndarray,
        centres: np.ndarray,
        counts: np.ndarray,
        target_mean: np.ndarray,
        target_var: np.ndarray,
        y_ndim: int,
        linear: tuple[np.ndarray, np.ndarray, np.ndarray] | None,
    ) -> None:
        """Store the fitted state and derive the compute tables (``grnn.kernel.KernelSums``).

        linear: None, or per-centre (input variance per dimension v_c, radius R_c, cross-
        covariance of scaled inputs and targets (n_c, d, k)) for the "linear" cluster model.
        """
        self.spread_ = spread
        self.x_offset_ = x_offset
        self.centres_ = np.ascontiguousarray(centres)
        self.counts_ = counts
        self.target_mean_ = target_mean
        self.target_var_ = target_var
        self.y_ndim_ = int(y_ndim)
        self.y_offset_ = (counts @ target_mean) / counts.sum()
        self.input_var_, self.radius_, self.target_cov_ = linear if linear else (None, None, None)
        cz = (self.centres_ - x_offset) / spread
        self._kernel = KernelSums(
            cz, counts, target_mean - self.y_offset_, target_var, linear, self.dtype
        )
        self._fitted = True

    # --------------------------------------------------------------- prediction
    @property
    def n_features_in_(self) -> int:
        """Number of input dimensions d."""
        self._require_fitted()
        return int(self.centres_.shape[1])

    @property
    def n_outputs_(self) -> int:
        """Number of target columns k."""
        self._require_fitted()
        return int(self.target_mean_.shape[1])

    @property
    def n_centres_(self) -> int:
        """Number of neurons after fitting (training points, or non-empty k-means centres)."""
        self._require_fitted()
        return int(self.centres_.shape[0])

    def predict(self, X: np.ndarray) -> np.ndarray:
        """Kernel-weighted mean for each query row of X (m, d): (m,) or (m, k) like y."""
        return self.predict_full(X).mean

    def predict_full(self, X: np.ndarray) -> GRNNPrediction:
        """Mean, std, log kernel mass and OOD flags for each query row of X (m, d)."""
        self._require_fitted()
        X = as_2d_float(X, "X", allow_empty=True)
        d = self.n_features_in_
        if X.shape[1] != d:
            raise ValueError(f"X has {X.shape[1]} columns, the model was fitted with {d}")
        valid = np.all(np.isfinite(X), axis=1)
        with np.errstate(over="ignore", invalid="ignore"):
            Z = (np.where(valid[:, None], X, self.x_offset_) - self.x_offset_) / self.spread_
        out = self._kernel.accumulate(
            Z,
            valid,
            batch_size=self.batch_size,
            max_batch_bytes=self.max_batch_bytes,
            n_threads=self.n_threads,
        )
        var = np.maximum(out.second - out.mean * out.mean, 0.0)
        mean = out.mean + out.corr + self.y_offset_
        std = np.sqrt(var)
        mean[~valid] = self.y_offset_
        std[~valid] = np.inf
        log_mass = np.minimum(out.log_mass, self._kernel.log_n_total)
        ood = ~valid | (log_mass < self.ood_log_mass)
        if self.y_ndim_ == 1:
            mean, std = mean[:, 0], std[:, 0]
        return GRNNPrediction(
            mean=mean, std=std, log_mass=log_mass, out_of_distribution=ood, invalid_input=~valid
        )

    def _require_fitted(self) -> None:
        if not self._fitted:
            raise RuntimeError("GRNN is not fitted: call fit() or GRNN.from_arrays() first")

    # ------------------------------------------------------------ serialisation
    def to_arrays(self, prefix: str = "") -> dict[str, np.ndarray]:
        """Return the fitted model as plain numpy arrays, keys prefixed (see ``grnn.arrays``)."""
        self._require_fitted()
        linear = None
        if self.target_cov_ is not None:
            linear = (self.input_var_, self.radius_, self.target_cov_)
        settings = {
            "dtype": self.dtype.name,
            "cluster_model": self.cluster_model,
            "ood_log_mass": self.ood_log_mass,
            "batch_size": self.batch_size,
            "n_centres": -1 if self.n_centres is None else self.n_centres,
            "max_batch_bytes": self.max_batch_bytes,
            "seed": self.seed,
            "kmeans_iter": self.kmeans_iter,
        }
        return fields_to_arrays(
            GRNNFields(
                settings=settings,
                spread=self.spread_,
                x_offset=self.x_offset_,
                centres=self.centres_,
                counts=self.counts_,
                target_mean=self.target_mean_,
                target_var=self.target_var_,
                y_ndim=self.y_ndim_,
                linear=linear,
            ),
            prefix,
        )

    @classmethod
    def from_arrays(cls, arrays: Mapping[str, np.ndarray], prefix: str = "") -> GRNN:
        """Rebuild a fitted model from ``to_arrays`` output; ValueError naming any bad field."""
        f = arrays_to_fields(arrays, prefix)
        settings = dict(f.settings)
        settings["dtype"] = np.dtype(settings["dtype"])
        if settings["n_centres"] == -1:
            settings["n_centres"] = None
        try:
            model = cls(f.spread if len(f.spread) > 1 else float(f.spread[0]), **settings)
        except ValueError as exc:
            raise ValueError(f"GRNN arrays: {exc}") from None
        model._set_state(
            spread=f.spread,
            x_offset=f.x_offset,
            centres=f.centres,
            counts=f.counts,
            target_mean=f.target_mean,
            target_var=f.target_var,
            y_ndim=f.y_ndim,
            linear=f.linear,
        )
        return model
