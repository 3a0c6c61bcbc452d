"""Held-out drives of cars the calibration is not told about (the book car is the micro car)."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

from road_id.calibration.parameters import scaled_vehicle
from road_id.model.road import make_profile
from road_id.model.simulation import Drive, simulate_drive
from road_id.model.vehicle import Vehicle, load_vehicle
from road_id.signals import Measurements, from_drive

# Seeds far from training (10_000...) and evaluation (500_000...) ranges, used by no other test.
SEED_BASE = 910_000


@dataclass(frozen=True)
class CarCase:
    """A true car (scales on the book car) and the drive it makes: 3 % noise, class C."""

    name: str
    scales: dict = field(default_factory=dict)
    speed_kmh: float = 75.0
    gd_n0_m3: float = 256e-6
    length_m: float = 2800.0
    seed: int = 0


CASES = {
    "book": CarCase("book", {}, 78.0, 300e-6, 2600.0, SEED_BASE + 1),
    "payload": CarCase("payload", {"mass": 1.22}, 68.0, 220e-6, 2700.0, SEED_BASE + 2),
    "dampers": CarCase(
        "dampers", {"damping_front": 0.7, "damping_rear": 0.7}, 86.0, 330e-6, 3000.0, SEED_BASE + 3
    ),
    "mix": CarCase(
        "mix",
        {"mass": 1.13, "damping_front": 0.8, "damping_rear": 0.8, "tyre": 0.9},
        62.0,
        260e-6,
        2500.0,
        SEED_BASE + 4,
    ),
}


def true_car(case: CarCase) -> Vehicle:
    return scaled_vehicle(load_vehicle(), case.scales)


@lru_cache(maxsize=8)
def case_drive(name: str, rate_hz: float = 500.0) -> Drive:
    """Return the case's drive over a class C road (filtered white noise).

    3 % noise on every channel.
    """
    case = CASES[name]
    u = case.speed_kmh / 3.6
    road = make_profile(case.gd_n0_m3, case.length_m + 20.0, seed=case.seed, x0_m=-10.0)
    return simulate_drive(
        true_car(case),
        road,
        u,
        duration_s=case.length_m / u,
        rate_hz=rate_hz,
        noise=0.03,
        seed=case.seed,
        start_m=0.0,
    )


def case_measurements(name: str, rate_hz: float = 500.0, use_roll: bool = False) -> Measurements:
    return from_drive(case_drive(name, rate_hz), use_roll=use_roll)
