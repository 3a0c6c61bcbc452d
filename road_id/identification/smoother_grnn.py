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

On roads rough enough for the tyres to leave them routinely (the lift-off regime, from the tyre
loads the linear car would need: :mod:`road_id.identification.smoother_features`) a second
GRNN trained on the MuJoCo car with push-only tyres takes over
(:mod:`road_id.identification.smoother_lift_off`), blended by the regime weight.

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
    N_FEATURES,
    N_PROFILE_FEATURES,
    profile_tracks,
    speed_at,
    track_features,
)
from road_id.identification.smoother_lift_off import LiftOffStage, lift_off_inputs
from road_id.identification.tyre_load import TyreLoad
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
    """Training pairs: features, residual / scale and what goes with them.

    The smoother's and the true elevations (m), the scale (m), the lift-off regime weight and
    the low-load flags.
    """

    z: np.ndarray
    r: np.ndarray
    estimate_m: np.ndarray
    truth_m: np.ndarray
    scale_m: np.ndarray
    regime: np.ndarray
    low_load: np.ndarray

    def take(self, rows: np.ndarray) -> "Pairs":
        """Return the pairs at ``rows`` (indices or a mask)."""
        return Pairs(*(getattr(self, k)[rows] for k in Pairs.__annotations__))


def smoother_profile(vehicle: Vehicle, m: Measurements, use_roll: bool) -> ProfileEstimate:
    """Return the smoother's band-limited profile of a whole record."""
    return KalmanIdentifier(vehicle, use_roll).estimate(m)


def profile_pairs(
    est: ProfileEstimate,
    speed_mps: np.ndarray,
    truth: np.ndarray | None,
    use_roll: bool,
    load: TyreLoad,
    step: int = 1,
) -> Pairs:
    """Features at every ``step``-th point of each corrected track, stacked track after track.

    ``truth`` (len(est), 3) [left, right, avg] band-limited truth at the points, or None;
    ``load`` the tyre loads of the car the profile was estimated for.
    """
    dx = float(np.median(np.diff(est.distance_m))) if len(est) > 1 else 0.1
    cols = {"left_m": 0, "right_m": 1, "avg_m": 2}
    parts: list[Pairs] = []
    rows = np.arange(0, len(est), step)
    for name in profile_tracks(use_roll):
        e = getattr(est, name)
        f = track_features(e, speed_mps, est.distance_m, dx, load)
        t = truth[:, cols[name]] if truth is not None else np.full(e.size, np.nan)
        parts.append(
            Pairs(
                z=f.z[rows],
                r=((t - e) / f.scale_m)[rows],
                estimate_m=e[rows],
                truth_m=t[rows],
                scale_m=f.scale_m[rows],
                regime=f.regime[rows],
                low_load=f.low_load[rows],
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
    return profile_pairs(est, speed, truth, use_roll, TyreLoad(vehicle), step)


def _stack(pairs: list[Pairs]) -> Pairs:
    return Pairs(*(np.concatenate([getattr(p, k) for p in pairs]) for k in Pairs.__annotations__))


def _relative_error(p: Pairs, correction_m: np.ndarray) -> float:
    num = np.sum((p.estimate_m + correction_m - p.truth_m) ** 2)
    return float(np.sqrt(num / np.sum(p.truth_m**2)))


def _is_lift_off(d: PreparedDrive) -> bool:
    return d.meta.get("tyre_model") == "lift_off"


@dataclass
class SmootherGRNN:
    """GRNN correction and learned uncertainty on the smoother's profile.

    ``grnn`` is the linear stage (the first four features, trained on the linear car);
    ``lift_off`` the stage for the lift-off regime (None: a model trained without lift-off
    drives, or written before the stage existed), each with its shrink.
    """

    config: FeatureConfig
    grnn: GRNN
    shrink: float
    lift_off: LiftOffStage | None = None

    method = "grnn-smoother"
    uses_more_drives: ClassVar[bool] = False
    separates_tracks: ClassVar[bool] = True
    row_subset: ClassVar[bool] = False
    profile_stage: ClassVar[bool] = True  # works on Measurements through the smoother
    model_version: ClassVar[int] = 2  # 2: the lift-off stage
    # The smoother knows the speed, so a coarse speed grid over the whole range suffices; the
    # drives are short because the smoother is the costly part of training.
    training_defaults: ClassVar[dict] = {
        "speeds_kmh": (30.0, 50.0, 70.0, 90.0, 110.0, 130.0),
        "length_m": SMOOTHER_STRETCH_M,
        # Class E on the MuJoCo car with push-only tyres: the lift-off stage's drives.
        "lift_off": tuple((float(u), "E") for u in range(50, 120, 10)),
    }

    @classmethod
    def fit(cls, drives: TrainingDrives) -> "SmootherGRNN":
        """Run the smoother over the drives; fit both stages, choosing spreads and shrinks."""
        if drives.vehicle is None:
            raise ValueError("grnn-smoother needs the vehicle of its training drives")
        roll = drives.config.use_roll
        pairs: dict[tuple[bool, bool], list[Pairs]] = {}
        for valid, group in ((False, drives.all_first), (True, drives.all_validation)):
            for d in group:
                drives.progress(f"smoothing {d.meta.get('speed_kmh', '?')} km/h drive")
                key = (valid, _is_lift_off(d))
                pairs.setdefault(key, []).append(drive_pairs(drives.vehicle, d, roll, PAIR_STEP))
        if (False, False) not in pairs or (True, False) not in pairs:
            raise ValueError("grnn-smoother needs linear-car training and validation drives")
        tr, va = _stack(pairs[False, False]), _stack(pairs[True, False])
        zt, zv = tr.z[:, :N_PROFILE_FEATURES], va.z[:, :N_PROFILE_FEATURES]
        best: tuple[float, float, float] | None = None
        for sp in SPREADS:
            g = GRNN(np.array([sp, sp, sp, SPEED_SPREAD])).fit(zt, tr.r)
            corr = np.asarray(g.predict(zv)).ravel() * va.scale_m
            for shrink in SHRINKS:
                err = _relative_error(va, shrink * corr)
                if best is None or err < best[0] - 1e-6:
                    best = (err, sp, shrink)
        assert best is not None
        _, sp, shrink = best
        grnn = GRNN(np.array([sp, sp, sp, SPEED_SPREAD]), n_centres=drives.n_centres).fit(zt, tr.r)
        stage = None
        if (False, True) in pairs and (True, True) in pairs:
            drives.progress("fitting the lift-off stage")
            lt, lv = _stack(pairs[False, True]), _stack(pairs[True, True])
            lt, lv = lt.take(lt.regime > 0), lv.take(lv.regime > 0)
            stage = LiftOffStage.fit(
                (lift_off_inputs(lt.z, lt.scale_m), lt.r),
                (lift_off_inputs(lv.z, lv.scale_m), lv.scale_m, lv.estimate_m, lv.truth_m),
                drives.n_centres,
            )
        return cls(config=drives.config, grnn=grnn, shrink=shrink, lift_off=stage)

    def predict(self, dec: Decimated, rows: np.ndarray | None = None):
        """Not used: this estimator works on the smoother's profile (:meth:`correct`)."""
        raise NotImplementedError("grnn-smoother corrects a smoother profile: use correct()")

    def _stage_outputs(self, p: Pairs) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Correction (m), sigma (m) and OOD flags at the pairs, both stages blended."""
        full = self.grnn.predict_full(p.z[:, :N_PROFILE_FEATURES])
        mean = np.asarray(full.mean).ravel() * p.scale_m
        corr = self.shrink * mean
        # the learned spread around the learned mean, plus the part of the mean not applied
        sigma = np.hypot(np.asarray(full.std).ravel() * p.scale_m, (1.0 - self.shrink) * mean)
        ood = np.asarray(full.out_of_distribution, dtype=bool)
        w = p.regime if self.lift_off is not None else np.zeros(len(p.r))
        inside = w > 0
        if inside.any():
            assert self.lift_off is not None
            q = p.take(inside)
            m, s, o = self.lift_off.predict(lift_off_inputs(q.z, q.scale_m))
            m, s = m * q.scale_m, s * q.scale_m
            k = self.lift_off.shrink
            wi = w[inside]
            corr[inside] = (1.0 - wi) * corr[inside] + wi * k * m
            sigma[inside] = (1.0 - wi) * sigma[inside] + wi * np.hypot(s, (1.0 - k) * m)
            ood[inside] = np.where(wi >= 0.5, o, ood[inside])
        return corr, sigma, ood

    def correct(
        self,
        est: ProfileEstimate,
        speed_mps: np.ndarray,
        load: TyreLoad,
        keep: np.ndarray | None = None,
    ) -> ProfileEstimate:
        """Return the smoother profile ``est`` corrected, with the learned sigma and OOD share.

        ``speed_mps`` is the speed at each of its points, ``load`` the tyre loads of the car it
        was estimated for. With ``keep`` (a mask of its points) only those are corrected and
        returned; their features still see the whole of ``est``. The estimate's
        ``lift_off_fraction`` is the share of its points where the linear car would need less
        than a tenth of the static tyre load (a tyre probably in the air).
        """
        use_roll = self.config.use_roll
        keep = np.ones(len(est), dtype=bool) if keep is None else np.asarray(keep, dtype=bool)
        p = profile_pairs(est, speed_mps, None, use_roll, load)
        est = est.subset(keep) if not keep.all() else est
        if len(est) == 0:
            return replace(est, method=self.method)
        rows = np.concatenate(
            [i * keep.size + np.flatnonzero(keep) for i in range(len(p.z) // keep.size)]
        )
        kept = p.take(rows)
        corr, sigma, ood = self._stage_outputs(kept)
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
            lift_off_fraction=float(kept.low_load.mean()),
        )

    def to_arrays(self) -> dict[str, np.ndarray]:
        """Return the arrays that a model file stores for this estimator."""
        arrays = {**self.grnn.to_arrays(prefix="grnn_"), "smoother_shrink": np.array(self.shrink)}
        if self.lift_off is not None:
            arrays.update(self.lift_off.grnn.to_arrays(prefix="lift_off_grnn_"))
            arrays["lift_off_shrink"] = np.array(self.lift_off.shrink)
        return arrays

    @classmethod
    def from_arrays(cls, config: FeatureConfig, arrays: dict[str, np.ndarray]) -> "SmootherGRNN":
        """Rebuild the estimator from a model file's arrays (the lift-off stage if stored)."""
        keys = ("smoother_shrink", "lift_off_shrink")
        shrinks = {k: float(arrays[k]) for k in keys if k in arrays}
        for key, value in shrinks.items():
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"{key} must lie in [0, 1], got {value}")
        grnn = GRNN.from_arrays(arrays, prefix="grnn_")
        if grnn.n_features_in_ != N_PROFILE_FEATURES:
            raise ValueError(
                f"the linear stage has {grnn.n_features_in_} features, not {N_PROFILE_FEATURES}"
            )
        stage = None
        if "lift_off_shrink" in shrinks:
            lift = GRNN.from_arrays(arrays, prefix="lift_off_grnn_")
            if lift.n_features_in_ != N_FEATURES + 1:
                raise ValueError(
                    f"the lift-off stage has {lift.n_features_in_} features, not {N_FEATURES + 1}"
                )
            stage = LiftOffStage(grnn=lift, shrink=shrinks["lift_off_shrink"])
        return cls(config=config, grnn=grnn, shrink=shrinks["smoother_shrink"], lift_off=stage)
