"""The data-driven road identifiers, trained on simulated drives and applied to any measurements.

* ``grnn-paper`` -- the paper's literal form: a GRNN from the instantaneous body-centroid vertical
  and pitch accelerations ``[z5''(t), z7''(t)]`` to the raw road elevation under the front tyres.
  Faithful, and without skill on roads it was not trained on (docs/identifiability.md section 6).
* ``grnn-window`` -- a plain sliding-window GRNN: the kernel works on a normalised centred window
  of accelerations (+-0.25 s). Better, but kernel bias in ~40 dimensions limits it.
* ``ridge`` -- a windowed linear inverse filter (+-1.5 s by default) per training speed,
  interpolated in speed.
* ``grnn`` (default) -- kernel regression over a learned low-dimensional projection: the inputs are
  the speed-interpolated ridge outputs (normalised by their trailing RMS, so the map is
  independent of road class) and the speed; the GRNN learns the correction those linear outputs
  need, with a kernel-weighted uncertainty and an out-of-distribution flag.

All estimate the band-limited front-track elevation at each identifier sample (the road under the
front axle at that sample's time; the centred window gives a fixed latency). Design and measured
figures of each: docs/identifiers/.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import ClassVar

import numpy as np

from road_id.identification.dataset import PreparedDrive, TrainingDrives
from road_id.identification.features import (
    Decimated,
    FeatureConfig,
    trailing_rms,
    window_matrix,
)
from road_id.identification.grnn import GRNN
from road_id.identification.profile import EstimateSamples

# The ridge identifier lives in its own module; these names stay importable from here.
from road_id.identification.speed_ridge import RIDGE_ALPHAS as RIDGE_ALPHAS
from road_id.identification.speed_ridge import SpeedRidge as SpeedRidge
from road_id.identification.speed_ridge import _tracks_from_avg
from road_id.identification.speed_ridge import train_speed_ridge as train_speed_ridge

SCALE_WINDOW_S = 10.0
SCALE_FLOOR_M = 1e-4
TRACKS = ("left", "right", "avg")


# ------------------------------------------------------------------------ projected GRNN (default)
@dataclass
class ProjectedGRNN:
    """GRNN predicting the ridge's correction.

    Its inputs are ``[ridge outputs / scale, speed / speed_unit]``.
    """

    ridge: SpeedRidge
    grnn: GRNN
    speed_unit_mps: float

    method = "grnn"
    uses_more_drives: ClassVar[bool] = True  # fit() calls drives.more()
    separates_tracks: ClassVar[bool] = True  # with roll, left and right are separate estimates
    row_subset: ClassVar[bool] = True  # predict(rows=...) runs the costly stage only there

    @classmethod
    def fit(cls, drives: TrainingDrives) -> "ProjectedGRNN":
        """Train the ridge, then the GRNN correction on more drives."""
        ridge = SpeedRidge.fit(drives)
        second = drives.more()
        drives.progress("fitting the GRNN correction")
        return train_projected_grnn(
            ridge, second, drives.all_validation, drives.n_centres, estimator=cls
        )

    @classmethod
    def from_arrays(cls, config: FeatureConfig, arrays: dict[str, np.ndarray]) -> "ProjectedGRNN":
        """Rebuild the estimator from a model file's arrays."""
        return cls(
            ridge=SpeedRidge.from_arrays(config, arrays),
            grnn=GRNN.from_arrays(arrays, prefix="grnn_"),
            speed_unit_mps=float(arrays["speed_unit_mps"]),
        )

    @property
    def config(self) -> FeatureConfig:
        """Feature configuration of the ridge stage."""
        return self.ridge.config

    def _inputs(self, dec: Decimated) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        p, outside = self.ridge.interpolate(self.ridge.projections(dec), dec.speed_mps)
        valid = self.ridge.valid_rows(dec)
        scale = trailing_rms(
            p[:, 2], valid, int(SCALE_WINDOW_S * self.config.rate_hz), SCALE_FLOOR_M
        )
        cols = [0, 1] if self.config.use_roll else [2]
        z = np.column_stack([p[:, cols] / scale[:, None], dec.speed_mps / self.speed_unit_mps])
        return z, p, scale, valid & ~outside

    def predict(self, dec: Decimated, rows: np.ndarray | None = None) -> EstimateSamples:
        """Estimate at every sample.

        With ``rows``, the kernel stage runs only there (others invalid).
        """
        z, p, scale, valid = self._inputs(dec)
        rows = np.arange(z.shape[0]) if rows is None else np.asarray(rows)
        k = 2 if self.config.use_roll else 1
        corr, std = np.zeros((z.shape[0], k)), np.zeros((z.shape[0], k))
        ood = np.ones(z.shape[0], dtype=bool)
        if rows.size:
            full = self.grnn.predict_full(z[rows])
            corr[rows] = np.asarray(full.mean).reshape(rows.size, k) * scale[rows, None]
            std[rows] = np.asarray(full.std).reshape(rows.size, k) * scale[rows, None]
            ood[rows] = np.asarray(full.out_of_distribution)
        subset = np.zeros(z.shape[0], dtype=bool)
        subset[rows] = True
        valid = valid & subset
        if self.config.use_roll:
            left, right = p[:, 0] + corr[:, 0], p[:, 1] + corr[:, 1]
            value = np.column_stack([left, right, 0.5 * (left + right)])
            sigma = np.column_stack([std[:, 0], std[:, 1], 0.5 * np.hypot(std[:, 0], std[:, 1])])
        else:
            value = _tracks_from_avg(p[:, 2] + corr[:, 0])
            sigma = _tracks_from_avg(std[:, 0])
        return EstimateSamples(
            value=value, sigma=sigma, valid=valid, out_of_distribution=ood | ~valid
        )

    def training_pairs(
        self, drives: list[PreparedDrive], step: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """Return GRNN inputs and scaled ridge corrections at every ``step``-th valid sample."""
        zs, rs = [], []
        for d in drives:
            z, p, scale, valid = self._inputs(d.dec)
            rows = np.flatnonzero(valid)[::step]
            cols = [0, 1] if self.config.use_roll else [2]
            zs.append(z[rows])
            rs.append((d.target_band[rows][:, cols] - p[rows][:, cols]) / scale[rows, None])
        return np.vstack(zs), np.vstack(rs)

    def to_arrays(self) -> dict[str, np.ndarray]:
        """Return the arrays that a model file stores for this estimator."""
        return {
            **self.ridge.to_arrays(),
            **self.grnn.to_arrays(prefix="grnn_"),
            "speed_unit_mps": np.array(self.speed_unit_mps),
        }


def _thin(n: int, limit: int) -> np.ndarray:
    """Evenly spread row indices, at most ``limit`` of them."""
    return np.arange(0, n, max(1, int(np.ceil(n / limit))))


SEARCH_TRAIN_POINTS = 20_000
SEARCH_QUERIES = 5_000


def train_projected_grnn(
    ridge: SpeedRidge,
    train: list[PreparedDrive],
    validation: list[PreparedDrive],
    n_centres: int | None,
    spreads_p: tuple[float, ...] = (0.1, 0.2, 0.4, 0.8),
    spreads_u: tuple[float, ...] = (0.5, 1.0),
    step: int = 4,
    seed: int = 0,
    estimator: type[ProjectedGRNN] = ProjectedGRNN,
) -> ProjectedGRNN:
    """Fit the correction GRNN (of the ``estimator`` class, a :class:`ProjectedGRNN`).

    The anisotropic spread (input units) is chosen on held-out drives with an exact GRNN on an even
    subsample; the final model uses every training pair (clustered if asked).
    """
    speed_unit = 5.0  # m/s: a spread of 1 in speed units is 18 km/h
    model = estimator(ridge=ridge, grnn=GRNN(1.0), speed_unit_mps=speed_unit)
    Z, R = model.training_pairs(train, step)
    Zv, Rv = model.training_pairs(validation, step)
    sub, vsub = _thin(len(Z), SEARCH_TRAIN_POINTS), _thin(len(Zv), SEARCH_QUERIES)
    n_p = Z.shape[1] - 1
    scores = {}
    for sp in spreads_p:
        for su in spreads_u:
            g = GRNN(np.array([sp] * n_p + [su])).fit(Z[sub], R[sub])
            scores[(sp, su)] = float(
                np.sqrt(np.mean((g.predict(Zv[vsub]).reshape(Rv[vsub].shape) - Rv[vsub]) ** 2))
            )
    sp, su = min(scores, key=scores.get)
    model.grnn = GRNN(np.array([sp] * n_p + [su]), n_centres=n_centres, seed=seed).fit(Z, R)
    return model


# --------------------------------------------------------------------------- plain window GRNN
PLAIN_WINDOW = FeatureConfig(window_s=(-0.25, 0.25), tap_step=5)


@dataclass
class WindowGRNN:
    """GRNN on a window of accelerations, every channel divided by the trailing RMS of z5''."""

    config: FeatureConfig
    grnn: GRNN

    method = "grnn-window"
    uses_more_drives: ClassVar[bool] = False  # fit() calls drives.more()
    separates_tracks: ClassVar[bool] = True
    row_subset: ClassVar[bool] = False

    @classmethod
    def fit(cls, drives: TrainingDrives) -> "WindowGRNN":
        """Train on all first drives, the spread chosen on the validation drives."""
        return train_window_grnn(
            drives.all_first, drives.all_validation, drives.config.use_roll, drives.n_centres
        )

    @classmethod
    def from_arrays(cls, config: FeatureConfig, arrays: dict[str, np.ndarray]) -> "WindowGRNN":
        """Rebuild the estimator from a model file's arrays."""
        return cls(config=config, grnn=GRNN.from_arrays(arrays, prefix="grnn_"))

    def _inputs(
        self, dec: Decimated, rows: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        n_win = int(SCALE_WINDOW_S * self.config.rate_hz)
        scale = trailing_rms(dec.acc[:, 0], dec.valid, n_win, 1e-6)
        X, ok = window_matrix(dec.acc / scale[:, None], dec.valid, self.config, rows)
        return X, ok & (dec.speed_mps[rows if rows is not None else slice(None)] > 0.5), scale

    def predict(self, dec: Decimated, rows: np.ndarray | None = None) -> EstimateSamples:
        """Estimate at every sample of a whole record (``rows`` is not supported)."""
        if rows is not None:
            raise NotImplementedError("the plain window GRNN runs on whole records only")
        X, ok, scale = self._inputs(dec)
        full = self.grnn.predict_full(X)
        # Targets are elevation per unit of acceleration scale (the map is linear in road
        # amplitude).
        mean = np.atleast_2d(full.mean.T).T * scale[:, None]
        std = np.atleast_2d(full.std.T).T * scale[:, None]
        value, sigma = (
            (mean, std)
            if self.config.use_roll
            else (_tracks_from_avg(mean[:, -1]), _tracks_from_avg(std[:, -1]))
        )
        return EstimateSamples(
            value=value,
            sigma=sigma,
            valid=ok,
            out_of_distribution=np.asarray(full.out_of_distribution),
        )

    def to_arrays(self) -> dict[str, np.ndarray]:
        """Return the arrays that a model file stores for this estimator."""
        return self.grnn.to_arrays(prefix="grnn_")


def train_window_grnn(
    train: list[PreparedDrive],
    validation: list[PreparedDrive],
    use_roll: bool,
    n_centres: int | None,
    spreads: tuple[float, ...] = (1.0, 2.0, 4.0, 8.0),
    step: int = 4,
    seed: int = 0,
    config: FeatureConfig = PLAIN_WINDOW,
) -> WindowGRNN:
    """Train the plain window GRNN; the spread is chosen on the validation drives."""
    config = replace(config, use_roll=use_roll)
    model = WindowGRNN(config=config, grnn=GRNN(1.0))

    def pairs(drives: list[PreparedDrive], stride: int) -> tuple[np.ndarray, np.ndarray]:
        xs, ys = [], []
        for d in drives:
            rows = np.arange(0, len(d), stride)
            X, ok, scale = model._inputs(d.dec, rows)
            ys.append(d.target_band[rows][ok] / scale[rows][ok, None])
            xs.append(X[ok])
        return np.vstack(xs), np.vstack(ys)

    X, Y = pairs(train, step)
    Xv, Yv = pairs(validation, step * 2)
    sub, vsub = _thin(len(X), SEARCH_TRAIN_POINTS), _thin(len(Xv), SEARCH_QUERIES)
    scores = {
        sp: float(
            np.sqrt(
                np.mean(
                    (GRNN(sp, dtype=np.float32).fit(X[sub], Y[sub]).predict(Xv[vsub]) - Yv[vsub])
                    ** 2
                )
            )
        )
        for sp in spreads
    }
    model.grnn = GRNN(
        min(scores, key=scores.get), dtype=np.float32, n_centres=n_centres, seed=seed
    ).fit(X, Y)
    return model


# --------------------------------------------------------------------------- paper-literal GRNN
PAPER_FEATURES = FeatureConfig(window_s=(0.0, 0.0), tap_step=1)


@dataclass
class PaperGRNN:
    """The paper's GRNN.

    Maps [z5''(t), z7''(t)] (standardised) to the raw front-track elevation at time t.
    """

    config: FeatureConfig
    grnn: GRNN
    input_std: np.ndarray

    method = "grnn-paper"
    uses_more_drives: ClassVar[bool] = False  # fit() calls drives.more()
    separates_tracks: ClassVar[bool] = False  # bounce and pitch only: one value for both tracks
    row_subset: ClassVar[bool] = False

    @classmethod
    def fit(cls, drives: TrainingDrives) -> "PaperGRNN":
        """Train on all first drives, the spread chosen on the validation drives."""
        return train_paper_grnn(drives.all_first, drives.all_validation)

    @classmethod
    def from_arrays(cls, config: FeatureConfig, arrays: dict[str, np.ndarray]) -> "PaperGRNN":
        """Rebuild the estimator from a model file's arrays."""
        return cls(
            config=config,
            grnn=GRNN.from_arrays(arrays, prefix="grnn_"),
            input_std=np.asarray(arrays["paper_input_std"], dtype=float),
        )

    def predict(self, dec: Decimated, rows: np.ndarray | None = None) -> EstimateSamples:
        """Estimate at every sample of a whole record (``rows`` is not supported)."""
        if rows is not None:
            raise NotImplementedError("the paper-literal GRNN runs on whole records only")
        X = dec.acc[:, [0, 2]] / self.input_std
        full = self.grnn.predict_full(X)
        mean = np.atleast_2d(full.mean.T).T
        std = np.atleast_2d(full.std.T).T
        return EstimateSamples(
            value=mean,
            sigma=std,
            valid=dec.valid.copy(),
            out_of_distribution=np.asarray(full.out_of_distribution),
        )

    def to_arrays(self) -> dict[str, np.ndarray]:
        """Return the arrays that a model file stores for this estimator."""
        return {**self.grnn.to_arrays(prefix="grnn_"), "paper_input_std": self.input_std}


def train_paper_grnn(
    train: list[PreparedDrive],
    validation: list[PreparedDrive],
    spreads: tuple[float, ...] = (0.05, 0.1, 0.2, 0.5, 1.0),
    step: int = 2,
) -> PaperGRNN:
    """Train the paper-literal GRNN; the spread is chosen on the validation drives."""
    X = np.vstack([d.dec.acc[::step][:, [0, 2]] for d in train])
    Y = np.vstack([d.target_raw[::step] for d in train])
    std = X.std(axis=0)
    Xv = np.vstack([d.dec.acc[::step][:, [0, 2]] for d in validation]) / std
    Yv = np.vstack([d.target_raw[::step] for d in validation])
    # The paper's network keeps every training sample as a neuron; the spread search uses an even
    # subsample.
    sub, vsub = _thin(len(X), SEARCH_TRAIN_POINTS), _thin(len(Xv), SEARCH_QUERIES)
    scores = {
        sp: float(
            np.sqrt(
                np.mean(
                    (
                        GRNN(sp, dtype=np.float32).fit(X[sub] / std, Y[sub]).predict(Xv[vsub])
                        - Yv[vsub]
                    )
                    ** 2
                )
            )
        )
        for sp in spreads
    }
    grnn = GRNN(min(scores, key=scores.get), dtype=np.float32).fit(X / std, Y)
    return PaperGRNN(config=PAPER_FEATURES, grnn=grnn, input_std=std)
