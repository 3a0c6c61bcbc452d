"""``grnn-smoother``: a GRNN that learns what the model-based smoother gets wrong.

Stage one is the Kalman smoother on the 7-DOF car (:mod:`road_id.identification.model_based`):
it knows the vehicle and the speed, so it works at any speed and while the speed changes. Stage
two is a GRNN over the features of the smoother's profile
(:mod:`road_id.identification.smoother_features`); it is trained on simulated drives against
the band-limited truth and gives

* a correction of the smoother's elevation, weighted by ``shrink`` (0, 1/2 or 1: whichever
  predicts the held-out validation drives best, so a correction that does not generalise is
  switched off instead of shipped),
* a 1-sigma learned from the residuals the smoother actually made on roads of the same
  features (so stretches the linear model describes badly, such as a tyre off the road, get a
  larger sigma), and
* the GRNN's out-of-distribution flag.

Design and measured figures: docs/identifiers/grnn-smoother.md.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import ClassVar

import numpy as np

from road_id.identification.dataset import PreparedDrive, TrainingDrives, band_truth
from road_id.identification.features import Decimated, FeatureConfig
from road_id.identification.grnn import GRNN
from road_id.identification.model_based import KalmanIdentifier
from road_id.identification.profile import ProfileEstimate
from road_id.identification.smoother_features import (
    profile_tracks,
    speed_at,
    track_features,
)
from road_id.model.vehicle import Vehicle
from road_id.series import trapezoid_distance
from road_id.signals import Measurements

SHRINKS = (0.0, 0.5, 1.0)
SPREADS = (0.25, 0.5, 1.0, 2.0)  # kernel spread (feature units) of the first three features
SPEED_SPREAD = 1.0  # in SPEED_UNIT_MPS: 18 km/h
SMOOTHER_STRETCH_M = 600.0  # of each training drive the smoother is run on (its cost)
PAIR_STEP = 2  # every 2nd grid point (0.2 m) is a training pair


@dataclass
class Pairs:
    """Training pairs: features, residual / scale, the smoother's and the true elevations (m)."""

    z: np.ndarray
    r: np.ndarray
    estimate_m: np.ndarray
    truth_m: np.ndarray
    scale_m: np.ndarray


def smoother_profile(vehicle: Vehicle, m: Measurements, use_roll: bool) -> ProfileEstimate:
    """Return the smoother's band-limited profile of a whole record."""
    return KalmanIdentifier(vehicle, use_roll).estimate(m)


def profile_pairs(
    est: ProfileEstimate,
    speed_mps: np.ndarray,
    truth: np.ndarray | None,
    use_roll: bool,
    step: int = 1,
) -> Pairs:
    """Features at every ``step``-th point of each corrected track, stacked track after track.

    ``truth`` (len(est), 3) [left, right, avg] band-limited truth at the points, or None.
    """
    dx = float(np.median(np.diff(est.distance_m))) if len(est) > 1 else 0.1
    cols = {"left_m": 0, "right_m": 1, "avg_m": 2}
    parts: list[Pairs] = []
    rows = np.arange(0, len(est), step)
    for name in profile_tracks(use_roll):
        e = getattr(est, name)
        f = track_features(e, speed_mps, est.distance_m, dx)
        t = truth[:, cols[name]] if truth is not None else np.full(e.size, np.nan)
        parts.append(
            Pairs(
                z=f.z[rows],
                r=((t - e) / f.scale_m)[rows],
                estimate_m=e[rows],
                truth_m=t[rows],
                scale_m=f.scale_m[rows],
            )
        )
    return Pairs(*(np.concatenate([getattr(p, k) for p in parts]) for k in Pairs.__annotations__))


def _crop(m: Measurements, distance_m: np.ndarray, max_m: float) -> Measurements:
    """Return the first ``max_m`` (m) of a record."""
    n = int(np.searchsorted(distance_m, distance_m[0] + max_m)) + 1
    if n >= len(m):
        return m
    imu = m.imu
    if imu is not None:
        imu = replace(
            imu, specific_force_mps2=imu.specific_force_mps2[:n], gyro_radps=imu.gyro_radps[:n]
        )
    return replace(
        m,
        time_s=m.time_s[:n],
        speed_mps=m.speed_mps[:n],
        body_acc=m.body_acc[:n],
        valid=m.valid[:n],
        imu=imu,
    )


def drive_pairs(vehicle: Vehicle, d: PreparedDrive, use_roll: bool, step: int) -> Pairs:
    """Run the smoother over a training drive's measurements and pair it with the truth."""
    if d.source is None or d.truth_distance_m is None or d.truth_front_m is None:
        raise ValueError("grnn-smoother trains on drives prepared with their measurements")
    sample_distance = trapezoid_distance(d.source.time_s, d.source.speed_mps)
    m = _crop(d.source, sample_distance, SMOOTHER_STRETCH_M)
    est = smoother_profile(vehicle, m, use_roll)
    truth = band_truth(d.truth_distance_m, d.truth_front_m, est.distance_m, d.band_m)
    speed = speed_at(est.time_s, m.time_s, m.speed_mps)
    return profile_pairs(est, speed, truth, use_roll, step)


def _stack(pairs: list[Pairs]) -> Pairs:
    return Pairs(*(np.concatenate([getattr(p, k) for p in pairs]) for k in Pairs.__annotations__))


def _relative_error(p: Pairs, correction_m: np.ndarray) -> float:
    num = np.sum((p.estimate_m + correction_m - p.truth_m) ** 2)
    return float(np.sqrt(num / np.sum(p.truth_m**2)))


@dataclass
class SmootherGRNN:
    """GRNN correction and learned uncertainty on the smoother's profile."""

    config: FeatureConfig
    grnn: GRNN
    shrink: float

    method = "grnn-smoother"
    uses_more_drives: ClassVar[bool] = False
    separates_tracks: ClassVar[bool] = True
    row_subset: ClassVar[bool] = False
    profile_stage: ClassVar[bool] = True  # works on Measurements through the smoother
    # The smoother knows the speed, so a coarse speed grid over the whole range suffices; the
    # drives are short because the smoother is the costly part of training.
    training_defaults: ClassVar[dict] = {
        "speeds_kmh": (30.0, 50.0, 70.0, 90.0, 110.0, 130.0),
        "length_m": SMOOTHER_STRETCH_M,
    }

    @classmethod
    def fit(cls, drives: TrainingDrives) -> "SmootherGRNN":
        """Run the smoother over the drives; fit the GRNN and choose spread and shrink."""
        if drives.vehicle is None:
            raise ValueError("grnn-smoother needs the vehicle of its training drives")
        roll = drives.config.use_roll
        train, valid = [], []
        for group, out in ((drives.all_first, train), (drives.all_validation, valid)):
            for d in group:
                drives.progress(f"smoothing {d.meta.get('speed_kmh', '?')} km/h drive")
                out.append(drive_pairs(drives.vehicle, d, roll, PAIR_STEP))
        tr, va = _stack(train), _stack(valid)
        best: tuple[float, float, float] | None = None
        for sp in SPREADS:
            g = GRNN(np.array([sp, sp, sp, SPEED_SPREAD])).fit(tr.z, tr.r)
            corr = np.asarray(g.predict(va.z)).ravel() * va.scale_m
            for shrink in SHRINKS:
                err = _relative_error(va, shrink * corr)
                if best is None or err < best[0] - 1e-6:
                    best = (err, sp, shrink)
        assert best is not None
        _, sp, shrink = best
        grnn = GRNN(np.array([sp, sp, sp, SPEED_SPREAD]), n_centres=drives.n_centres).fit(
            tr.z, tr.r
        )
        return cls(config=drives.config, grnn=grnn, shrink=shrink)

    def predict(self, dec: Decimated, rows: np.ndarray | None = None):
        """Not used: this estimator works on the smoother's profile (:meth:`correct`)."""
        raise NotImplementedError("grnn-smoother corrects a smoother profile: use correct()")

    def correct(
        self, est: ProfileEstimate, speed_mps: np.ndarray, keep: np.ndarray | None = None
    ) -> ProfileEstimate:
        """Return the smoother profile ``est`` corrected, with the learned sigma and OOD share.

        ``speed_mps`` is the speed at each of its points. With ``keep`` (a mask of its points)
        only those are corrected and returned; their features still see the whole of ``est``.
        """
        use_roll = self.config.use_roll
        keep = np.ones(len(est), dtype=bool) if keep is None else np.asarray(keep, dtype=bool)
        p = profile_pairs(est, speed_mps, None, use_roll)
        est = est.subset(keep) if not keep.all() else est
        if len(est) == 0:
            return replace(est, method=self.method)
        rows = np.concatenate(
            [i * keep.size + np.flatnonzero(keep) for i in range(len(p.z) // keep.size)]
        )
        full = self.grnn.predict_full(p.z[rows])
        scale = p.scale_m[rows]
        mean = np.asarray(full.mean).ravel() * scale
        corr = self.shrink * mean
        # the learned spread around the learned mean, plus the part of the mean not applied
        sigma = np.hypot(np.asarray(full.std).ravel() * scale, (1.0 - self.shrink) * mean)
        ood = np.asarray(full.out_of_distribution, dtype=bool)
        n = len(est)
        out = {}
        for i, name in enumerate(profile_tracks(use_roll)):
            out[name] = getattr(est, name) + corr[i * n : (i + 1) * n]
            out["sigma_" + name] = sigma[i * n : (i + 1) * n]
        if use_roll:
            left, right = out["left_m"], out["right_m"]
            avg = 0.5 * (left + right)
            s_avg = 0.5 * np.hypot(out["sigma_left_m"], out["sigma_right_m"])
        else:
            avg, s_avg = out["avg_m"], out["sigma_avg_m"]
            left = right = avg
            out["sigma_left_m"] = out["sigma_right_m"] = s_avg
        return replace(
            est,
            left_m=np.array(left),
            right_m=np.array(right),
            avg_m=np.array(avg),
            sigma_left_m=np.array(out["sigma_left_m"]),
            sigma_right_m=np.array(out["sigma_right_m"]),
            sigma_avg_m=np.array(s_avg),
            method=self.method,
            out_of_distribution_fraction=float(ood.mean()),
        )

    def to_arrays(self) -> dict[str, np.ndarray]:
        """Return the arrays that a model file stores for this estimator."""
        return {**self.grnn.to_arrays(prefix="grnn_"), "smoother_shrink": np.array(self.shrink)}

    @classmethod
    def from_arrays(cls, config: FeatureConfig, arrays: dict[str, np.ndarray]) -> "SmootherGRNN":
        """Rebuild the estimator from a model file's arrays."""
        shrink = float(arrays["smoother_shrink"])
        if not 0.0 <= shrink <= 1.0:
            raise ValueError(f"smoother_shrink must lie in [0, 1], got {shrink}")
        return cls(config=config, grnn=GRNN.from_arrays(arrays, prefix="grnn_"), shrink=shrink)
