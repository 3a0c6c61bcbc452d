"""The batched kernel sums behind ``GRNN.predict_full``, in spread-scaled units.

- Inputs are centred on the training mean and divided by the spread (z = (x - x0) / spread),
  so the kernel is exp(-||z - c||^2 / 2).
- Queries are processed in batches; per batch one matrix product gives all log-weights
  log(n_c / n_max) - ||z - c||^2 / 2 = z.c - ||c||^2/2 + log(n_c/n_max) - ||z||^2/2 (the bias
  terms ride along as extra columns of the product), one in-place ``exp``, and a second
  product with [1, y - y0, (y - y0)^2 + within-centre variance] gives the weight sum and the
  first two moments. Peak memory per batch: one ``rows x n_centres`` buffer of ``dtype``
  (``rows = min(batch_size, max_batch_bytes // (n_centres * itemsize), 2^19 / (n_centres *
  max(d + 2, 1 + 2k)))``: the last bound keeps each BLAS call on one thread, see
  ``BLAS_ONE_THREAD_MNK``), reused across batches (the "linear" cluster model needs a second
  one), plus O(rows * (d + k)).
- Stability (log-sum-exp): the log-weights above are already shifted by the per-query upper
  bound of the log-weight (its value at zero distance, log n_max - 0), so no weight exceeds
  1 (up to rounding of the expansion, bounded by eps * ||z||^2) and nothing overflows. Queries
  whose weights would all underflow (summed weight below a dtype-specific floor) or that lie
  so far from the data that the expansion loses precision are recomputed in float64 with the
  exact per-query maximum log-weight subtracted: the largest weight is then exactly 1, the
  prediction is finite and, far from all data, equals the nearest centre's target (for the
  "linear" cluster model: the dominating centre's capped trend value).
- float32 halves memory traffic; its log-weights carry an absolute rounding error of about
  6e-8 * (||z||^2 + ||c||^2) (in spreads^2), which is why queries beyond ``_Q_LIMIT`` spreads^2
  go to the float64 path. The predictive std in float32 has an absolute precision of about
  3e-4 * rms(y - mean(y)) (it is a difference of moments).
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np

from road_id.identification.grnn.blas import BLAS_ONE_THREAD_MNK

# Queries with ||z||^2 / 2 above this (in spreads^2) are computed on the float64 path, where
# the expansion's rounding error eps * ||z||^2 stays small against the log-weights.
_Q_LIMIT = {np.dtype(np.float32): 1.0e3, np.dtype(np.float64): 1.0e10}
# Log-weights are clamped below here before exp. Products of the weights with target moments
# and trend terms (down to ~1e-12) must stay normal numbers: subnormal arithmetic takes a slow
# microcode path on x86, ten times slower for the whole product.
_LOG_W_FLOOR = {np.dtype(np.float32): -50.0, np.dtype(np.float64): -600.0}
# A query is recomputed on the float64 path when its summed weight (relative to the zero-distance
# bound) is below this floor, or when the clamped weights (at most n_c * exp(floor)) could
# exceed 1e-7 (float32) / 1e-12 (float64) of it: then its largest weights may have been clamped.
_S0_FLOOR = {np.dtype(np.float32): 1.0e-20, np.dtype(np.float64): 1.0e-250}
_S0_REL = {np.dtype(np.float32): 1.0e7, np.dtype(np.float64): 1.0e12}
# Scaled query coordinates are clipped to this magnitude on the float64 path so that products
# stay finite (a query 1e100 spreads away is as far as any further one).
_Z_CLIP = 1.0e100


class Accumulator:
    """Per-query results of predict_full, filled batch by batch (targets relative to y0)."""

    def __init__(self, m: int, k: int) -> None:
        self.mean = np.zeros((m, k))
        self.second = np.zeros((m, k))
        self.corr = np.zeros((m, k))
        self.log_mass = np.full(m, -np.inf)

    def store(
        self, rows: np.ndarray, s: np.ndarray, corr: np.ndarray | None, log_mass: np.ndarray
    ) -> None:
        """Store a batch's results at query ``rows``.

        ``s`` holds the moment sums [1, y, second] and ``corr`` the linear model's trend sums (or
        None); both are stored divided by the summed weight ``s[:, 0]``, ``log_mass`` as given.
        """
        k = self.mean.shape[1]
        s0 = s[:, :1]
        self.mean[rows] = s[:, 1 : 1 + k] / s0
        self.second[rows] = s[:, 1 + k :] / s0
        if corr is not None:
            self.corr[rows] = corr / s0
        self.log_mass[rows] = log_mass


class KernelSums:
    """The compute tables of a fitted GRNN and the kernel sums over them for a query batch.

    cz: (n_c, d) centres in spread-scaled units; counts: (n_c,) members; dev: (n_c, k) centre
    mean targets minus the training mean y0; target_var: (n_c, k) within-centre variances;
    linear: None or (input_var, radius, target_cov) of the "linear" cluster model (see
    ``GRNN``); dtype: compute dtype of the fast path.

    Log-weight of centre c at scaled query z (t_c = 1 + v_c; t_c = 1 without ``linear``):
    L_c = log n_c - (d/2) log t_c - |z - c|^2 / (2 t_c) = beta_c - |z - c|^2 / (2 t_c).
    Both paths compute L_c - M, M = max_c beta_c, so that every weight is <= 1.
    """

    def __init__(
        self,
        cz: np.ndarray,
        counts: np.ndarray,
        dev: np.ndarray,
        target_var: np.ndarray,
        linear: tuple[np.ndarray, np.ndarray, np.ndarray] | None,
        dtype: np.dtype,
    ) -> None:
        self.dtype = dtype
        n_c, d = cz.shape
        self.n_centres, self.n_features, self.n_outputs = n_c, d, dev.shape[1]
        self.linear = linear is not None
        t = np.ones(n_c) if linear is None else 1.0 + linear[0]
        beta = np.log(counts) - 0.5 * d * np.log(t)
        self.log_w_shift = float(beta.max())
        self.log_n_total = float(np.log(counts.sum()))
        self._beta_rel = beta - self.log_w_shift
        self._inv_t = 1.0 / t
        self._inv_t_min = float(self._inv_t.min())
        self._czt64 = cz * self._inv_t[:, None]
        self._bias64 = self._beta_rel - 0.5 * self._inv_t * np.einsum("ij,ij->i", cz, cz)
        self._moments64 = np.hstack([np.ones((n_c, 1)), dev, dev * dev + target_var])
        # Fast path: [z, 1, -|z|^2/2] @ [c/t, bias, 1/t]^T gives L - M directly.
        caug = np.hstack([self._czt64, self._bias64[:, None], self._inv_t[:, None]])
        self._caug_t = np.ascontiguousarray(caug.T, dtype=dtype)
        self._moments = np.ascontiguousarray(self._moments64, dtype=dtype)
        if linear is not None:
            v, radius, cov = linear
            k = cov.shape[2]
            # correction of centre c: f_c * (z - c) . cov_c, f_c = min(1/t_c, R_c / (v_c |z - c|))
            self._rho = np.where(v > 0, radius / np.where(v > 0, v, 1.0), 0.0)
            self._two_t = 2.0 * t
            ccov = np.einsum("cd,cdk->ck", cz, cov)
            self._corr64 = np.hstack([cov.reshape(n_c, d * k), ccov])
            self._corr = np.ascontiguousarray(self._corr64, dtype=dtype)
            self._lin_dt = {
                dt: tuple(
                    a.astype(dt) for a in (self._beta_rel, self._two_t, self._rho, self._inv_t)
                )
                for dt in {np.dtype(np.float64), dtype}
            }

    def accumulate(
        self,
        Z: np.ndarray,
        valid: np.ndarray,
        *,
        batch_size: int,
        max_batch_bytes: int,
        n_threads: int,
    ) -> Accumulator:
        """Kernel-weighted moments (relative to y0) and log mass for the valid rows of Z (m, d).

        Z: scaled queries (z = (x - x0) / spread), any finite value in the invalid rows.
        """
        m, d = Z.shape
        Z = np.clip(Z, -_Z_CLIP, _Z_CLIP)
        q = 0.5 * np.einsum("ij,ij->i", Z, Z)
        out = Accumulator(m, self.n_outputs)
        slow = valid & ~(q <= _Q_LIMIT[self.dtype])
        fast_rows = np.flatnonzero(valid & ~slow)
        rows_per_batch = self.rows_per_batch(batch_size, max_batch_bytes)
        zaug = np.empty((len(fast_rows), d + 2), self.dtype)
        zaug[:, :d] = Z[fast_rows]
        zaug[:, d] = 1.0
        zaug[:, d + 1] = -q[fast_rows]
        zrows = Z[fast_rows]
        starts = list(range(0, len(fast_rows), rows_per_batch))
        n_workers = min(n_threads, len(starts))
        if n_workers <= 1:
            sums, corrs = self._fast_batches(zaug, zrows, rows_per_batch)
        else:  # numpy releases the GIL in these calls: contiguous shares of the batches
            edges = [starts[len(starts) * i // n_workers] for i in range(n_workers)] + [len(zaug)]
            with ThreadPoolExecutor(n_workers) as pool:
                parts = list(
                    pool.map(
                        lambda i: self._fast_batches(
                            zaug[edges[i] : edges[i + 1]],
                            zrows[edges[i] : edges[i + 1]],
                            rows_per_batch,
                        ),
                        range(n_workers),
                    )
                )
            sums = [a for part in parts for a in part[0]]
            corrs = [a for part in parts for a in part[1]]
        too_small = np.zeros(0, dtype=np.intp)
        if len(fast_rows):
            s = np.vstack(sums).astype(np.float64)
            ok = s[:, 0] >= self._s0_min
            corr = np.vstack(corrs)[ok] if corrs else None
            out.store(fast_rows[ok], s[ok], corr, self.log_w_shift + np.log(s[ok, 0]))
            too_small = fast_rows[~ok]
        step = self.rows_per_batch(batch_size, max_batch_bytes, itemsize=8)
        self._exact_max(Z, q, np.concatenate([np.flatnonzero(slow), too_small]), out, step)
        return out

    def _fast_batches(
        self, zaug: np.ndarray, zrows: np.ndarray, rows_per_batch: int
    ) -> tuple[list[np.ndarray], list[np.ndarray]]:
        """Run the fast path over consecutive query rows.

        ``zaug = [z, 1, -|z|^2/2]`` in dtype, ``zrows = z``. Returns per batch the moment sums (and
        the linear model's trend sums), in dtype.
        """
        buf = np.empty((min(rows_per_batch, len(zaug)), self.n_centres), self.dtype)
        buf2 = np.empty_like(buf) if self.linear else None
        sums, corrs = [], []
        for start in range(0, len(zaug), rows_per_batch):
            zb = zaug[start : start + rows_per_batch]
            g = buf[: len(zb)]
            np.matmul(zb, self._caug_t, out=g)
            # Clamp to [floor, 0]: 0 is the exact bound (distance >= 0, beta_c <= M) undone by
            # rounding; the floor keeps the weights and their products normal numbers.
            np.clip(g, _LOG_W_FLOOR[self.dtype], 0.0, out=g)
            if buf2 is None:
                np.exp(g, out=g)
                sums.append(g @ self._moments)
                continue
            # |z - c|^2 = 2 t_c (beta_c - M - g), for the cap of the trend
            beta_rel, two_t = self._lin_dt[self.dtype][:2]
            dist2 = np.subtract(beta_rel, g, out=buf2[: len(zb)])
            dist2 *= two_t
            np.exp(g, out=g)
            s_b, corr_b = self._weighted_sums(
                g, dist2, zrows[start : start + len(zb)], self._moments, self._corr
            )
            sums.append(s_b)
            corrs.append(corr_b)
        return sums, corrs

    def _weighted_sums(
        self,
        w: np.ndarray,
        dist2: np.ndarray,
        zb: np.ndarray,
        moments: np.ndarray,
        corr_table: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Return the linear cluster model's sums, both float64; ``dist2`` is overwritten.

        They are the moment sums ``w @ [1, y - y0, second]`` and the summed trend correction
        ``sum_c w_c f_c (z - c) . cov_c``.
        """
        s = (w @ moments).astype(np.float64)
        d, k = self.n_features, self.n_outputs
        rho, inv_t = self._lin_dt[dist2.dtype][2:]
        with np.errstate(divide="ignore", invalid="ignore"):
            np.sqrt(dist2, out=dist2)
            np.divide(rho, dist2, out=dist2)
        # fmin, not minimum: 0/0 (a one-member centre at the query, or rounding just below 0)
        # gives NaN, for which fmin returns the uncapped 1/t_c (and cov_c = 0 for one member)
        np.fmin(dist2, inv_t, out=dist2)
        dist2 *= w
        t = (dist2 @ corr_table).astype(np.float64)
        corr = np.einsum("rd,rdk->rk", zb, t[:, : d * k].reshape(len(zb), d, k)) - t[:, d * k :]
        return s, corr

    def _exact_max(
        self, Z: np.ndarray, q: np.ndarray, rows: np.ndarray, out: Accumulator, step: int
    ) -> None:
        """float64 path with the exact per-query maximum log-weight subtracted (far queries)."""
        rows = rows.astype(np.intp)
        if len(rows) == 0:
            return
        for start in range(0, len(rows), step):
            rr = rows[start : start + step]
            # L - M + q / t_min: the part of |z|^2 common to all centres is left out, so that
            # it cannot swamp the differences between centres for a query far from the data.
            g = Z[rr] @ self._czt64.T
            g += self._bias64
            if np.any(self._inv_t != self._inv_t_min):
                g -= np.outer(q[rr], self._inv_t - self._inv_t_min)
            dist2 = None
            if self.linear:
                dist2 = (self._beta_rel + (q[rr] * self._inv_t_min)[:, None] - g) * self._two_t
                np.maximum(dist2, 0.0, out=dist2)
            gmax = g.max(axis=1)
            g -= gmax[:, None]
            np.maximum(g, _LOG_W_FLOOR[np.dtype(np.float64)], out=g)
            np.exp(g, out=g)
            if dist2 is None:
                s, corr = g @ self._moments64, None
            else:
                s, corr = self._weighted_sums(g, dist2, Z[rr], self._moments64, self._corr64)
            out.store(
                rr, s, corr, self.log_w_shift + gmax - q[rr] * self._inv_t_min + np.log(s[:, 0])
            )

    @property
    def _s0_min(self) -> float:
        floor = float(np.exp(_LOG_W_FLOOR[self.dtype]))
        return max(_S0_FLOOR[self.dtype], self.n_centres * floor * _S0_REL[self.dtype])

    def rows_per_batch(
        self, batch_size: int, max_batch_bytes: int, itemsize: int | None = None
    ) -> int:
        """Return the queries per batch: the least of batch_size, the buffer cap, the BLAS cap."""
        n_c, d, k = self.n_centres, self.n_features, self.n_outputs
        width = max(d + 2, 1 + 2 * k, (d + 1) * k if self.linear else 0)
        per_row = n_c * (itemsize or self.dtype.itemsize)
        return max(
            1,
            min(
                batch_size, max_batch_bytes // per_row, (BLAS_ONE_THREAD_MNK - 1) // (n_c * width)
            ),
        )
