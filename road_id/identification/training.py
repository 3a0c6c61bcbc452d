"""Training: simulate drives over ISO roads with the vehicle model and fit an identifier.

Seeds are allocated from disjoint ranges: training and validation drives draw from
``TRAIN_SEED_BASE``; evaluation (:mod:`road_id.evaluation.evaluate`) draws from
``HELDOUT_SEED_BASE`` and refuses any seed a model was trained on.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass, field

import numpy as np

from road_id.identification import dataset
from road_id.identification.dataset import PreparedDrive, TrainingDrives
from road_id.identification.estimators import PaperGRNN, ProjectedGRNN, SpeedRidge, WindowGRNN
from road_id.identification.features import FeatureConfig
from road_id.identification.registry import learned_entry, learned_names
from road_id.identification.targets import DEFAULT_BAND_M
from road_id.model.iso8608 import class_gd_n0
from road_id.model.multibody_mjcf import TYRE_MODELS
from road_id.model.road import TrackProfile, make_profile
from road_id.model.road_truth import front_tracks
from road_id.model.simulation import Drive, simulate_drive
from road_id.model.vehicle import Vehicle
from road_id.series import trapezoid_distance
from road_id.signals import from_drive

ENGINES = ("linear", "multibody")
TRAIN_SEED_BASE = 10_000
HELDOUT_SEED_BASE = 500_000
Estimator = ProjectedGRNN | WindowGRNN | PaperGRNN | SpeedRidge


@dataclass(frozen=True)
class TrainingSpec:
    """What to train on.

    Speeds in km/h; classes ISO 8608 names; noise a fraction of each channel's RMS.
    """

    method: str = "grnn"
    speeds_kmh: tuple[float, ...] = (40.0, 50.0, 60.0, 70.0, 80.0, 90.0, 100.0, 110.0, 120.0)
    classes: tuple[str, ...] = ("B", "C", "D")
    noise: float = 0.05
    use_roll: bool = False
    length_m: float = 1500.0
    input_rate_hz: float = 1000.0
    rate_hz: float = 200.0
    window_s: tuple[float, float] = (-3.0, 3.0)  # long waves at low speed need the long window
    band_m: tuple[float, float] = DEFAULT_BAND_M
    n_centres: int | None = (
        2000  # clustered GRNN (k-means centres); None = every training pair a neuron
    )
    source: str = "body"  # 'body' accelerations, or 'imu' signals at the vehicle's IMU pose
    # The car the drives are simulated with: the 7-DOF 'linear' model, or the MuJoCo
    # 'multibody' car with a 'point' (bilateral) or 'lift_off' (push-only) tyre.
    engine: str = "linear"
    tyre_model: str = "point"
    # Extra (speed km/h, class) drives of the MuJoCo car with lift-off tyres, for the learned
    # stages that learn what the linear model gets wrong; with a validation drive per class
    # at the middle of their speeds. Body accelerations only: an IMU-source spec skips them.
    lift_off: tuple[tuple[float, str], ...] = ()

    def __post_init__(self) -> None:
        if self.method not in learned_names():
            raise ValueError(
                f"unknown method {self.method!r}; choose one of {', '.join(learned_names())}"
            )
        if not self.speeds_kmh or any(not s > 0 for s in self.speeds_kmh):
            raise ValueError("training speeds must be positive km/h values")
        for c in self.classes:
            class_gd_n0(c)
        if not 0 <= self.noise < 1:
            raise ValueError(f"noise must be a fraction in [0, 1), got {self.noise}")
        if not 50.0 <= self.input_rate_hz <= 20_000.0:
            raise ValueError(f"input rate must be 50 Hz to 20 kHz, got {self.input_rate_hz:g}")
        if self.source not in ("body", "imu"):
            raise ValueError(f"unknown source {self.source!r}; use 'body' or 'imu'")
        lo, hi = self.window_s
        if not (np.isfinite(lo) and np.isfinite(hi) and lo <= hi):
            raise ValueError(
                "window_s must be finite (before, after) with before <= after, "
                f"got {self.window_s}"
            )
        if self.engine not in ENGINES:
            raise ValueError(f"unknown engine {self.engine!r}; use {' or '.join(ENGINES)}")
        if self.tyre_model not in TYRE_MODELS:
            raise ValueError(
                f"unknown tyre model {self.tyre_model!r}; use {' or '.join(TYRE_MODELS)}"
            )
        if self.engine == "linear" and self.tyre_model != "point":
            raise ValueError("the linear car has a point tyre; lift-off needs engine 'multibody'")
        if self.engine == "multibody" and self.source != "body":
            raise ValueError("the multibody car gives body accelerations only (source 'body')")
        for speed, cls in self.lift_off:
            if not speed > 0:
                raise ValueError(f"lift-off drive speeds must be positive km/h, got {speed}")
            class_gd_n0(cls)

    def lift_off_drives(self) -> tuple[list[tuple[float, str]], list[tuple[float, str]]]:
        """Return the lift-off (speed, class) training drives and their validation drives."""
        if self.source != "body" or not self.lift_off:
            return [], []
        pairs = [(float(u), c) for u, c in self.lift_off]
        classes = sorted({c for _, c in pairs})
        middle = float(np.median([u for u, _ in pairs]))
        return pairs, [(middle, c) for c in classes]

    def as_dict(self) -> dict:
        """Return the spec as a plain dict."""
        return asdict(self)

    @classmethod
    def for_method(cls, method: str, **fields: object) -> "TrainingSpec":
        """Return the spec of ``method`` with its estimator's own training defaults.

        An estimator class may set ``training_defaults`` (a dict of spec fields, e.g. a
        smoother-based one trains on shorter drives over the whole speed range); explicit
        ``fields`` win.
        """
        if method not in learned_names():
            names = ", ".join(learned_names())
            raise ValueError(f"unknown method {method!r}; choose one of {names}")
        own = getattr(learned_entry(method).estimator, "training_defaults", {})
        return cls(method=method, **{**own, **fields})


@dataclass
class TrainedModel:
    """A fitted estimator with everything needed to check it is applied to the right data."""

    spec: TrainingSpec
    estimator: Estimator
    vehicle_digest: str
    vehicle_name: str
    seeds: list[int] = field(default_factory=list)

    @property
    def method(self) -> str:
        """Name of the trained method."""
        return self.spec.method

    @property
    def config(self) -> FeatureConfig:
        """Feature configuration of the fitted estimator."""
        return self.estimator.config


def _linear_drive(
    vehicle: Vehicle,
    road: TrackProfile,
    u: float,
    length_m: float,
    rate_hz: float,
    noise: float,
    seed: int,
    jitter_s: float,
    drop_fraction: float,
) -> Drive:
    return simulate_drive(
        vehicle,
        road,
        u,
        duration_s=length_m / u,
        rate_hz=rate_hz,
        noise=noise,
        seed=seed,
        start_m=0.0,
        jitter_s=jitter_s,
        drop_fraction=drop_fraction,
    )


def simulate_prepared(
    vehicle: Vehicle,
    speed_kmh: float,
    road_class: str,
    seed: int,
    *,
    length_m: float,
    noise: float,
    input_rate_hz: float,
    rate_hz: float,
    band_m: tuple[float, float],
    use_roll: bool,
    source: str = "body",
    road_method: str = "fwn",
    gd_n0_m3: float | None = None,
    jitter_s: float = 0.0,
    drop_fraction: float = 0.0,
    keep_source: bool = False,
    engine: str = "linear",
    tyre_model: str = "point",
) -> PreparedDrive:
    """One simulated drive at constant speed, prepared with band-limited front-track truth.

    ``source`` 'imu' simulates the vehicle's IMU (at its pose) and converts it as a real one is.
    ``engine`` 'multibody' drives the MuJoCo car (``tyre_model`` 'point' or 'lift_off') over a
    harmonic-sum road (smooth between samples, as its integrator needs).
    """
    u = speed_kmh / 3.6
    gd = class_gd_n0(road_class) if gd_n0_m3 is None else gd_n0_m3
    margin = vehicle.wheelbase_m + 5.0
    if engine == "multibody":
        road_method = "harmonic"
    road = make_profile(gd, length_m + 2 * margin, method=road_method, seed=seed, x0_m=-margin)
    if engine == "multibody":
        # MuJoCo is imported only by the runs that drive it
        from road_id.model.multibody import simulate_multibody_drive

        drive = simulate_multibody_drive(
            vehicle,
            road,
            u,
            duration_s=length_m / u,
            rate_hz=input_rate_hz,
            noise=noise,
            seed=seed,
            start_m=0.0,
            tyre_model=tyre_model,
        )
        m = from_drive(drive, source="body", use_roll=use_roll)
    else:
        drive = _linear_drive(
            vehicle, road, u, length_m, input_rate_hz, noise, seed, jitter_s, drop_fraction
        )
        m = from_drive(drive, source=source, use_roll=use_roll)
    # The road itself every 0.01 m (a slow stream's samples are too sparse for the band's short
    # waves), in the frame of the measurement grid, whose first sample may lie after the drive's.
    truth_m, q_front = front_tracks(drive)
    start = np.interp(m.time_s[0], drive.time_s, trapezoid_distance(drive.time_s, drive.speed_mps))
    return dataset.prepare(
        m,
        rate_hz,
        q_front,
        band_m,
        truth_distance_m=truth_m - start,
        meta={
            "speed_kmh": speed_kmh,
            "road_class": road_class,
            "seed": seed,
            "noise": noise,
            "road_method": road_method,
            "engine": engine,
            "tyre_model": tyre_model if engine == "multibody" else "point",
        },
        keep_source=keep_source,
    )


class _Seeds:
    def __init__(self, base: int) -> None:
        self._next = base
        self.used: list[int] = []

    def take(self) -> int:
        self._next += 1
        self.used.append(self._next)
        return self._next


def planned_drives(spec: TrainingSpec) -> int:
    """How many drives :func:`train` simulates for ``spec`` (for a progress bar)."""
    n = len(spec.speeds_kmh) * (len(spec.classes) + 1)
    n += sum(len(part) for part in spec.lift_off_drives())
    if learned_entry(spec.method).estimator.uses_more_drives:
        n += len(spec.speeds_kmh) * len(spec.classes)
    return n


def train(
    vehicle: Vehicle, spec: TrainingSpec, progress: Callable[[str], None] | None = None
) -> TrainedModel:
    """Simulate the training and validation drives and fit ``spec.method``.

    Drives: for every speed and class one ridge-training drive and one GRNN-training drive, and per
    speed one class-C validation drive (penalty and spread selection). All at constant speed.
    """
    seeds = _Seeds(TRAIN_SEED_BASE)
    say = progress or (lambda _msg: None)
    keep_source = getattr(learned_entry(spec.method).estimator, "profile_stage", False)

    def make(speed: float, cls: str, lift_off: bool = False) -> PreparedDrive:
        say(f"simulating {speed:g} km/h class {cls}" + (" (lift-off tyres)" if lift_off else ""))
        return simulate_prepared(
            vehicle,
            speed,
            cls,
            seeds.take(),
            length_m=spec.length_m,
            noise=spec.noise,
            input_rate_hz=spec.input_rate_hz,
            rate_hz=spec.rate_hz,
            band_m=spec.band_m,
            use_roll=spec.use_roll,
            source=spec.source,
            keep_source=keep_source,
            engine="multibody" if lift_off else spec.engine,
            tyre_model="lift_off" if lift_off else spec.tyre_model,
        )

    config = FeatureConfig(rate_hz=spec.rate_hz, window_s=spec.window_s, use_roll=spec.use_roll)
    first = {u / 3.6: [make(u, c) for c in spec.classes] for u in spec.speeds_kmh}
    validation = {u / 3.6: [make(u, "C")] for u in spec.speeds_kmh}
    lift_train, lift_valid = spec.lift_off_drives()
    for group, pairs in ((first, lift_train), (validation, lift_valid)):
        for u, c in pairs:
            group.setdefault(u / 3.6, []).append(make(u, c, lift_off=True))
    drives = TrainingDrives(
        config=config,
        first=first,
        validation=validation,
        more=lambda: [make(u, c) for u in spec.speeds_kmh for c in spec.classes],
        n_centres=spec.n_centres,
        progress=say,
        vehicle=vehicle,
    )
    say(f"fitting {spec.method}")
    estimator: Estimator = learned_entry(spec.method).estimator.fit(drives)
    digest = vehicle.digest(include_imu=spec.source == "imu")
    return TrainedModel(
        spec=spec,
        estimator=estimator,
        vehicle_digest=digest,
        vehicle_name=vehicle.name,
        seeds=seeds.used,
    )
