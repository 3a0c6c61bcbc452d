"""Clustered GRNN centres: a seeded k-means of the spread-scaled inputs and each centre's summary.

A centre stands for its members through their count, mean target and target variance; for the
"linear" cluster model (see ``GRNN``) also through their input variance, radius and the
cross-covariance of inputs and targets. All inputs here are spread-scaled (z = (x - x0) / spread).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from road_id.identification.grnn.blas import BLAS_ONE_THREAD_MNK

_KMEANS_INIT_SAMPLE = 50_000


@dataclass(frozen=True)
class CentreSummary:
    """The k-means centres of a training set, each summarising its members.

    centres_z: (n_c, d) centres in spread-scaled input units.
    counts: (n_c,) members per centre (all >= 1: empty clusters are dropped).
    target_mean, target_var: (n_c, k) mean and variance of the members' targets.
    linear: None, or (input variance per dimension v_c (n_c,) in spreads^2, radius R_c (n_c,)
        in spreads, cross-covariance of scaled inputs and targets (n_c, d, k)).
    """

    centres_z: np.ndarray
    counts: np.ndarray
    target_mean: np.ndarray
    target_var: np.ndarray
    linear: tuple[np.ndarray, np.ndarray, np.ndarray] | None


def summarise_centres(
    Z: np.ndarray, Y: np.ndarray, n_centres: int, seed: int, max_iter: int, linear: bool
) -> CentreSummary:
    """k-means of the scaled inputs Z (n, d) into at most n_centres centres, targets Y (n, k).

    ``linear`` adds the per-centre input variance, radius and input-target covariance of the
    "linear" cluster model.
    """
    labels, centres_z = kmeans(Z, n_centres, seed, max_iter)
    counts = np.bincount(labels, minlength=len(centres_z)).astype(np.int64)
    t_mean = member_means(labels, Y, counts)
    y_dev = Y - t_mean[labels]
    t_var = member_means(labels, y_dev**2, counts)
    blob = None
    if linear:
        d = Z.shape[1]
        z_dev = Z - centres_z[labels]
        dist2 = np.einsum("ij,ij->i", z_dev, z_dev)
        radius = np.zeros(len(counts))
        np.maximum.at(radius, labels, np.sqrt(dist2))
        cov = np.empty((len(counts), d, Y.shape[1]))
        for j in range(d):  # column by column: no (n, d, k) temporary
            cov[:, j, :] = member_means(labels, z_dev[:, j : j + 1] * y_dev, counts)
        blob = (member_means(labels, dist2[:, None], counts)[:, 0] / d, radius, cov)
    return CentreSummary(
        centres_z=centres_z, counts=counts, target_mean=t_mean, target_var=t_var, linear=blob
    )


def member_means(labels: np.ndarray, values: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """Mean of the rows of values (n, p) over the members of each centre: (n_c, p)."""
    out = np.empty((len(counts), values.shape[1]))
    for j in range(values.shape[1]):
        out[:, j] = np.bincount(labels, weights=values[:, j], minlength=len(counts)) / counts
    return out


def kmeans(Z: np.ndarray, k: int, seed: int, max_iter: int) -> tuple[np.ndarray, np.ndarray]:
    """Seeded k-means (k-means++ init, Lloyd iterations). Returns (labels, centres), no empties."""
    rng = np.random.default_rng(seed)
    n = len(Z)
    sample = Z
    if n > _KMEANS_INIT_SAMPLE:
        sample = Z[rng.choice(n, _KMEANS_INIT_SAMPLE, replace=False)]
    centres = _kmeans_plus_plus(sample, k, rng)
    labels = _nearest(Z, centres)
    for _ in range(max_iter):
        centres, _counts = _cluster_means(Z, labels, centres)
        new_labels = _nearest(Z, centres)
        converged = np.array_equal(new_labels, labels)
        labels = new_labels
        if converged:
            break
    centres, counts = _cluster_means(Z, labels, centres)
    keep = counts > 0
    remap = np.cumsum(keep) - 1
    return remap[labels], centres[keep]


def _kmeans_plus_plus(Z: np.ndarray, k: int, rng: np.random.Generator) -> np.ndarray:
    """k-means++ seeding (D^2 sampling); stops early when fewer than k distinct points exist."""
    zz = np.einsum("ij,ij->i", Z, Z)
    first = int(rng.integers(len(Z)))
    chosen = [first]
    d2 = np.maximum(zz - 2.0 * (Z @ Z[first]) + zz[first], 0.0)
    for _ in range(1, k):
        cum = np.cumsum(d2)
        if cum[-1] <= 0:
            break
        j = min(int(np.searchsorted(cum, rng.random() * cum[-1], side="right")), len(Z) - 1)
        chosen.append(j)
        np.minimum(d2, np.maximum(zz - 2.0 * (Z @ Z[j]) + zz[j], 0.0), out=d2)
        d2[j] = 0.0  # exact zero for the chosen point (the expansion leaves rounding)
    return Z[chosen].copy()


def _nearest(Z: np.ndarray, centres: np.ndarray) -> np.ndarray:
    """Index of the nearest centre for each row (argmax of z.c - |c|^2/2), in row batches."""
    half_c2 = 0.5 * np.einsum("ij,ij->i", centres, centres)
    labels = np.empty(len(Z), dtype=np.intp)
    step = max(1, (BLAS_ONE_THREAD_MNK - 1) // (len(centres) * Z.shape[1]))
    for start in range(0, len(Z), step):
        s = Z[start : start + step] @ centres.T
        s -= half_c2
        labels[start : start + step] = np.argmax(s, axis=1)
    return labels


def _cluster_means(
    Z: np.ndarray, labels: np.ndarray, previous: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Member means per centre; an empty centre keeps its previous position."""
    k = len(previous)
    counts = np.bincount(labels, minlength=k)
    centres = previous.copy()
    nonempty = counts > 0
    for j in range(Z.shape[1]):
        sums = np.bincount(labels, weights=Z[:, j], minlength=k)
        centres[nonempty, j] = sums[nonempty] / counts[nonempty]
    return centres, counts
