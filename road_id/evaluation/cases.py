"""The held-out drives of ``road-id evaluate``: what each case drives and how it is simulated.

Seeds come from ``HELDOUT_SEED_BASE`` (never used in training). Beyond a base case and
one-factor sweeps (speed, class, noise, roll, engine, IMU input) the plan has, for the default
and the model-based identifiers, a speed sweep over 30-130 km/h in 5 km/h steps (classes B, C,
D in turn), a drive whose speed varies between 50 and 90 km/h at up to 2 m/s^2, and the MuJoCo
car with tyres that can leave the road (classes D and E at 80 km/h).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from road_id.identification import registry
from road_id.identification.training import HELDOUT_SEED_BASE
from road_id.model.iso8608 import class_gd_n0
from road_id.model.multibody import simulate_multibody_drive
from road_id.model.road import make_profile
from road_id.model.simulation import Drive, simulate_drive
from road_id.model.vehicle import Vehicle

SWEEP_SPEEDS_KMH = tuple(float(s) for s in range(30, 135, 5))
SWEEP_CLASSES = ("B", "C", "D")
SWEEP_LENGTH_M = 600.0
VARYING_LOW_KMH, VARYING_HIGH_KMH = 50.0, 90.0
VARYING_ACCEL_MPS2 = 2.0
VARYING_DURATION_S = 40.0


def varying_speed_mps(time_s: np.ndarray) -> np.ndarray:
    """Speed (m/s) of the varying drive: 50 -> 90 -> 50 km/h ... with |acceleration| <= 2 m/s^2.

    A cosine between the two speeds whose peak acceleration is ``VARYING_ACCEL_MPS2``.
    """
    lo, hi = VARYING_LOW_KMH / 3.6, VARYING_HIGH_KMH / 3.6
    amplitude = 0.5 * (hi - lo)
    omega = VARYING_ACCEL_MPS2 / amplitude
    return lo + amplitude * (1.0 - np.cos(omega * np.asarray(time_s, dtype=float)))


@dataclass(frozen=True)
class Case:
    """One held-out drive for one method. ``engine`` 'multibody' drives the MuJoCo car."""

    method: str
    speed_kmh: float
    road_class: str
    noise: float
    use_roll: bool
    seed: int
    engine: str = "linear"
    length_m: float = 1000.0
    label: str = ""
    # The input: 'body' centroid accelerations, or an 'imu' stream (specific force and gyro) at
    # rate_hz with jittered stamps and dropped samples, mounted at imu_position_m (body axes).
    source: str = "body"
    rate_hz: float = 1000.0
    jitter_s: float = 0.0
    drop_fraction: float = 0.0
    imu_position_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    # 'constant' speed_kmh, or 'varying' (varying_speed_mps; speed_kmh is its mean)
    speed_profile: str = "constant"
    tyre_model: str = "point"  # of the multibody car: 'point' or 'lift_off'

    @property
    def model_key(self) -> tuple:
        """Key of the learned model this case needs: one per method, roll and input kind."""
        if self.source == "body":
            return (self.method, self.use_roll)
        return (self.method, self.use_roll, self.source, self.rate_hz, self.imu_position_m)

    def vehicle(self, book: Vehicle) -> Vehicle:
        """Return the book car with the IMU where this case mounts it."""
        return replace(book, imu_position_m=tuple(self.imu_position_m))

    @property
    def input_text(self) -> str:
        """How the input was measured, for the table."""
        if self.source == "body":
            return "body"
        parts = [f"IMU {self.rate_hz:g} Hz"]
        if self.jitter_s:
            parts.append(f"{1e3 * self.jitter_s:g} ms jitter")
        if self.drop_fraction:
            parts.append(f"{100 * self.drop_fraction:g} % dropped")
        if any(self.imu_position_m):
            parts.append("at (" + ", ".join(f"{v:g}" for v in self.imu_position_m) + ") m")
        return ", ".join(parts)


ALL_METHODS = registry.names()


def _full_sweep(method: str) -> bool:
    """Whether a method gets the IMU, varying-speed and speed-sweep cases.

    The default, the model-based identifiers and those built on the smoother.
    """
    entry = registry.entry(method)
    if method == registry.DEFAULT or not entry.learned:
        return True
    return bool(getattr(entry.estimator, "profile_stage", False))


def plan(methods: tuple[str, ...] = ALL_METHODS, quick: bool = False) -> list[Case]:
    """List the evaluation cases: a base case and one-factor sweeps.

    The sweeps vary speed, class, noise, roll and engine; ``quick`` is a smaller grid.
    """
    seeds = iter(range(HELDOUT_SEED_BASE + 1, HELDOUT_SEED_BASE + 100_000))
    length = 600.0 if quick else 1000.0
    speeds = (55.0, 105.0) if quick else (40.0, 55.0, 75.0, 105.0, 120.0)
    classes = ("B", "E") if quick else ("B", "D", "E")
    cases: list[Case] = []
    for method in methods:

        def add(
            speed: float = 80.0,
            cls: str = "C",
            noise: float = 0.05,
            roll: bool = False,
            engine: str = "linear",
            label: str = "",
        ) -> None:
            cases.append(Case(method, speed, cls, noise, roll, next(seeds), engine, length, label))

        add(label="base")
        for s in speeds:
            add(speed=s, label="speed")
        for c in classes:
            add(cls=c, label="class")
        for n in (0.10,) if quick else (0.0, 0.10):
            add(noise=n, label="noise")
        entry = registry.entry(method)
        if entry.separates_tracks:
            add(roll=True, label="roll")
        if _full_sweep(method):
            # Real IMUs: the IMU layout at 1 kHz, a slow IMU, an irregular one off-centre.
            imu_cases = [((80.0, "C"), 1000.0, 0.0, 0.0, (0.0, 0.0, 0.0))]
            if not quick:
                imu_cases = [
                    ((65.0, "B"), 1000.0, 0.0, 0.0, (0.0, 0.0, 0.0)),
                    ((80.0, "C"), 1000.0, 0.0, 0.0, (0.0, 0.0, 0.0)),
                    ((105.0, "D"), 1000.0, 0.0, 0.0, (0.0, 0.0, 0.0)),
                    ((50.0, "D"), 100.0, 0.0, 0.0, (0.0, 0.0, 0.0)),
                    ((70.0, "C"), 401.3, 2e-4, 0.01, (0.6, 0.3, 0.25)),
                ]
            for (speed, cls), rate, jitter, drop, arm in imu_cases:
                cases.append(
                    Case(
                        method,
                        speed,
                        cls,
                        0.03,
                        False,
                        next(seeds),
                        "linear",
                        length,
                        "imu",
                        "imu",
                        rate,
                        jitter,
                        drop,
                        arm,
                    )
                )
        if not quick:
            add(engine="multibody", label="multibody")
            for c in ("D", "E"):
                cases.append(
                    Case(
                        method,
                        80.0,
                        c,
                        0.05,
                        False,
                        next(seeds),
                        "multibody",
                        length,
                        "lift-off",
                        tyre_model="lift_off",
                    )
                )
            if not entry.learned:  # it knows the speed: the whole speed x class grid
                for s in (40.0, 60.0, 80.0, 100.0, 120.0):
                    for c in ("B", "C", "D", "E"):
                        add(speed=s, cls=c, label="kalman-grid")
            if _full_sweep(method):
                mean_kmh = 0.5 * (VARYING_LOW_KMH + VARYING_HIGH_KMH)
                cases.append(
                    Case(
                        method,
                        mean_kmh,
                        "C",
                        0.05,
                        False,
                        next(seeds),
                        length_m=mean_kmh / 3.6 * VARYING_DURATION_S,
                        label="varying",
                        speed_profile="varying",
                    )
                )
                for i, s in enumerate(SWEEP_SPEEDS_KMH):
                    cls = SWEEP_CLASSES[i % len(SWEEP_CLASSES)]
                    cases.append(
                        Case(
                            method,
                            s,
                            cls,
                            0.05,
                            False,
                            next(seeds),
                            "linear",
                            SWEEP_LENGTH_M,
                            "sweep",
                        )
                    )
    return cases


def simulate_case(vehicle: Vehicle, case: Case) -> Drive:
    """Simulate the held-out drive of a case (fresh road and noise seed)."""
    u = case.speed_kmh / 3.6
    margin = vehicle.wheelbase_m + 5.0
    road_method = "harmonic" if case.engine == "multibody" else "fwn"
    if case.speed_profile == "varying":
        duration = VARYING_DURATION_S
        t = np.linspace(0.0, duration, 4001)
        driven = float(np.sum(0.5 * (varying_speed_mps(t[1:]) + varying_speed_mps(t[:-1]))) * t[1])
        speed = varying_speed_mps
    elif case.speed_profile == "constant":
        duration, driven, speed = case.length_m / u, case.length_m, u
    else:
        raise ValueError(f"unknown speed profile {case.speed_profile!r}")
    road = make_profile(
        class_gd_n0(case.road_class),
        driven + 2 * margin,
        method=road_method,
        seed=case.seed,
        x0_m=-margin,
    )
    if case.engine == "multibody":
        if case.speed_profile != "constant":
            raise ValueError("the multibody car drives at constant speed")
        return simulate_multibody_drive(
            vehicle,
            road,
            u,
            duration_s=duration,
            noise=case.noise,
            seed=case.seed,
            start_m=0.0,
            tyre_model=case.tyre_model,
        )
    return simulate_drive(
        case.vehicle(vehicle),
        road,
        speed,
        duration_s=duration,
        rate_hz=case.rate_hz,
        noise=case.noise,
        seed=case.seed,
        start_m=0.0,
        jitter_s=case.jitter_s,
        drop_fraction=case.drop_fraction,
    )
