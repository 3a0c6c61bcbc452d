"""A fitted GRNN as plain numpy arrays: the fields of a model file (``np.savez``, no pickles).

Keys (each with a caller's ``prefix`` prepended): schema_version, spread (d,), x_offset (d,),
centres (n_c, d) in input units, counts (n_c,), target_mean (n_c, k) and target_var (n_c, k):
the mean and variance of each centre's member targets (the variance rather than the mean
square, which would lose precision to cancellation), y_ndim, dtype ('float32'/'float64'),
n_centres (-1 = exact), batch_size, max_batch_bytes, seed, kmeans_iter, ood_log_mass,
cluster_model ('mean'/'linear'); with a fitted "linear" cluster model also input_var (n_c,) in
spreads^2, radius (n_c,) in spreads and target_cov (n_c, d, k) in spreads x target units.
n_threads (a property of the machine that runs the model) is not stored.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from road_id.identification.grnn.checks import CLUSTER_MODELS

SCHEMA_VERSION = 1


@dataclass(frozen=True)
class GRNNFields:
    """What a model file holds of a fitted GRNN (see the module docstring for units).

    settings: the constructor arguments other than spread and n_threads (dtype as its name,
        n_centres as -1 for the exact GRNN).
    spread .. y_ndim: the fitted state; linear: None, or (input_var, radius, target_cov) of a
        fitted "linear" cluster model.
    """

    settings: dict[str, object]
    spread: np.ndarray
    x_offset: np.ndarray
    centres: np.ndarray
    counts: np.ndarray
    target_mean: np.ndarray
    target_var: np.ndarray
    y_ndim: int
    linear: tuple[np.ndarray, np.ndarray, np.ndarray] | None


_INT_SETTINGS = ("n_centres", "batch_size", "max_batch_bytes", "seed", "kmeans_iter")


def fields_to_arrays(fields: GRNNFields, prefix: str = "") -> dict[str, np.ndarray]:
    """Return the arrays of a model file for ``fields``, each key with ``prefix`` prepended."""
    s = fields.settings
    a = {
        "schema_version": np.array(SCHEMA_VERSION, dtype=np.int64),
        "spread": fields.spread.copy(),
        "x_offset": fields.x_offset.copy(),
        "centres": fields.centres.copy(),
        "counts": fields.counts.copy(),
        "target_mean": fields.target_mean.copy(),
        "target_var": fields.target_var.copy(),
        "y_ndim": np.array(fields.y_ndim, dtype=np.int64),
        "dtype": np.array(s["dtype"]),
        **{key: np.array(s[key], dtype=np.int64) for key in _INT_SETTINGS},
        "ood_log_mass": np.array(s["ood_log_mass"], dtype=np.float64),
        "cluster_model": np.array(s["cluster_model"]),
    }
    if fields.linear is not None:
        a["input_var"], a["radius"], a["target_cov"] = (v.copy() for v in fields.linear)
    return {prefix + key: value for key, value in a.items()}


def arrays_to_fields(arrays: Mapping[str, np.ndarray], prefix: str = "") -> GRNNFields:
    """Read and check the fields written by ``fields_to_arrays``; ValueError naming a bad one.

    The settings are checked for type here and for range by the GRNN constructor.
    """

    def get(key: str) -> np.ndarray:
        if prefix + key not in arrays:
            raise ValueError(f"GRNN arrays: missing field '{prefix + key}'")
        return np.asarray(arrays[prefix + key])

    def scalar_int(key: str) -> int:
        v = get(key)
        if v.shape != () or v.dtype.kind not in "iu":
            raise ValueError(
                f"GRNN arrays: '{prefix + key}' must be an integer scalar, "
                f"got dtype {v.dtype} shape {v.shape}"
            )
        return int(v)

    def string(key: str, allowed: tuple[str, ...]) -> str:
        v = get(key)
        if v.dtype.kind != "U" or v.shape != () or str(v) not in allowed:
            raise ValueError(f"GRNN arrays: '{prefix + key}' must be one of {allowed}, got {v!r}")
        return str(v)

    def float_array(key: str, ndim: int) -> np.ndarray:
        v = get(key)
        if v.dtype.kind != "f" or v.ndim != ndim:
            raise ValueError(
                f"GRNN arrays: '{prefix + key}' must be a {ndim}-D float array, "
                f"got dtype {v.dtype} shape {v.shape}"
            )
        if not np.all(np.isfinite(v)):
            raise ValueError(f"GRNN arrays: '{prefix + key}' holds NaN or Inf")
        return v.astype(np.float64)

    version = scalar_int("schema_version")
    if version != SCHEMA_VERSION:
        raise ValueError(
            f"GRNN arrays: schema_version {version} is not supported "
            f"(this code reads version {SCHEMA_VERSION})"
        )
    spread = float_array("spread", 1)
    x_offset = float_array("x_offset", 1)
    centres = float_array("centres", 2)
    target_mean = float_array("target_mean", 2)
    if prefix + "target_var" not in arrays and prefix + "target_mean_sq" in arrays:
        # files written before the variance was stored directly (same schema otherwise)
        target_var = np.maximum(float_array("target_mean_sq", 2) - target_mean**2, 0.0)
    else:
        target_var = float_array("target_var", 2)
    counts = get("counts")
    d = len(spread)
    n_c = centres.shape[0]
    if d < 1 or np.any(spread <= 0):
        raise ValueError("GRNN arrays: 'spread' must be non-empty and positive")
    if x_offset.shape != (d,) or centres.shape[1:] != (d,):
        raise ValueError(
            f"GRNN arrays: 'x_offset' {x_offset.shape} and 'centres' "
            f"{centres.shape} must have {d} columns like 'spread'"
        )
    if n_c < 1:
        raise ValueError("GRNN arrays: 'centres' is empty")
    if counts.dtype.kind not in "iu" or counts.shape != (n_c,) or np.any(counts < 1):
        raise ValueError(
            f"GRNN arrays: 'counts' must be {n_c} positive integers, "
            f"got dtype {counts.dtype} shape {counts.shape}"
        )
    if (
        target_mean.shape[0] != n_c
        or target_mean.shape[1] < 1
        or target_var.shape != target_mean.shape
        or np.any(target_var < 0)
    ):
        raise ValueError(
            f"GRNN arrays: 'target_mean' {target_mean.shape} and "
            f"'target_var' {target_var.shape} must both be ({n_c}, k), "
            f"the variances non-negative"
        )
    y_ndim = scalar_int("y_ndim")
    if y_ndim not in (1, 2) or (y_ndim == 1 and target_mean.shape[1] != 1):
        raise ValueError(
            f"GRNN arrays: 'y_ndim' {y_ndim} does not fit {target_mean.shape[1]} output columns"
        )
    dtype_name = string("dtype", ("float32", "float64"))
    cluster_model = string("cluster_model", CLUSTER_MODELS)
    linear = None
    if prefix + "target_cov" in arrays:
        v = float_array("input_var", 1)
        radius = float_array("radius", 1)
        cov = float_array("target_cov", 3)
        if v.shape != (n_c,) or radius.shape != (n_c,) or np.any(v < 0) or np.any(radius < 0):
            raise ValueError(
                f"GRNN arrays: 'input_var' {v.shape} and 'radius' {radius.shape} "
                f"must be {n_c} non-negative values"
            )
        if cov.shape != (n_c, d, target_mean.shape[1]):
            raise ValueError(
                f"GRNN arrays: 'target_cov' {cov.shape} must be "
                f"({n_c}, {d}, {target_mean.shape[1]})"
            )
        if cluster_model != "linear":
            raise ValueError("GRNN arrays: 'target_cov' present but cluster_model is not 'linear'")
        linear = (v, radius, cov)
    ood = get("ood_log_mass")
    if ood.shape != () or ood.dtype.kind != "f":
        raise ValueError("GRNN arrays: 'ood_log_mass' must be a float scalar")
    settings = {
        "dtype": dtype_name,
        "cluster_model": cluster_model,
        "ood_log_mass": float(ood),
        **{key: scalar_int(key) for key in _INT_SETTINGS},
    }
    return GRNNFields(
        settings=settings,
        spread=spread,
        x_offset=x_offset,
        centres=centres,
        counts=counts.astype(np.int64),
        target_mean=target_mean,
        target_var=target_var,
        y_ndim=y_ndim,
        linear=linear,
    )
