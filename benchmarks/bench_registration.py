"""Registering passes at merge time: CPU and memory against the drives' own rating of stations.

Synthetic passes of the 5 km default route's length over one class C road (0.05 m lattice, the
rating grid of ``road-id batch``), each GPS-placed with a 1-3 m offset that wanders along the
route and read with a 10 % identification error: what :func:`road_id.fleet.registration.
register_passes` and :func:`road_id.fleet.registered_passes.registered_passes` (registration,
every pass rated again where registered, the frame's uncertainty) cost for 10, 20 and 40 passes.
The baseline, measured in the same run, is what one drive's task already spends rating its
stations (:func:`road_id.fleet.stations.rate_stretches` over the whole pass); peak memory is
Python's traced allocations during the merge step.

``python -m benchmarks registration``
"""

from __future__ import annotations

import time
import tracemalloc

import numpy as np

from road_id.fleet.network import Pass
from road_id.fleet.registered_passes import registered_passes
from road_id.fleet.registration import PassProfile, register_passes
from road_id.fleet.stations import Stretch, rate_stretches
from road_id.model.road import make_profile

DX_M = 0.05
LENGTH_M = 5000.0
STATION_M = 100.0
PASS_COUNTS = (10, 20, 40)


def _fleet(n: int, seed: int = 3) -> tuple[list[PassProfile], list[Stretch]]:
    rng = np.random.default_rng(seed)
    road = make_profile(256e-6, LENGTH_M + 100.0, seed=seed, x0_m=-50.0)
    z_road = 0.5 * (road.left_m + road.right_m)
    x = DX_M * np.arange(round(205.0 / DX_M), round((LENGTH_M - 205.0) / DX_M) + 1)
    profiles = []
    for i in range(n):
        offset = rng.normal(0, 1.5) + rng.normal(0, 0.5) * np.sin(x / 700.0 + rng.uniform(0, 6))
        z = np.interp(x + offset, road.distance_m, z_road)
        z = z + 0.1 * np.std(z) * rng.standard_normal(z.size)
        profiles.append(PassProfile(f"d{i:03d}", float(x[0]), DX_M, {"single": z}))
    stations = [
        Stretch(k, str(k), k * STATION_M, (k + 1) * STATION_M, ())
        for k in range(3, int(LENGTH_M / STATION_M) - 3)
    ]
    return profiles, stations


def _passes(profiles: list[PassProfile], stations: list[Stretch]) -> tuple[list[Pass], float]:
    """Each drive's own rating (GPS-placed) as a batch task does it; CPU (s) per drive."""
    out, start = [], time.process_time()
    for p in profiles:
        rated = rate_stretches(p.x_m, {"single": p.tracks["single"]}, stations)
        for k, row in rated.items():
            r = row["single"]
            out.append(
                Pass(k, "v0", r.iri_m_per_km, 0.01 * r.iri_m_per_km, None, None, 1e-4, p.drive_id)
            )
    return out, (time.process_time() - start) / len(profiles)


def main() -> None:
    """Print CPU (registration alone; the whole merge step) and memory per fleet size."""
    print(
        "register: register_passes alone; merge step: registration, every pass rated again, "
        "the frame's uncertainty (CPU s)"
    )
    print(
        f"{'passes':>6} {'register s':>11} {'merge step s':>13} {'per pass ms':>12} "
        f"{'x own rating':>13} {'peak MB':>8}"
    )
    for n in PASS_COUNTS:
        profiles, stations = _fleet(n)
        passes, own_s = _passes(profiles, stations)
        start = time.process_time()
        register_passes(profiles)
        register_s = time.process_time() - start
        tracemalloc.start()
        start = time.process_time()
        registered_passes(passes, profiles, stations)
        merge_s = time.process_time() - start
        peak = tracemalloc.get_traced_memory()[1] / 1e6
        tracemalloc.stop()
        per_pass = merge_s / n
        print(
            f"{n:>6} {register_s:>11.2f} {merge_s:>13.2f} {1e3 * per_pass:>12.0f} "
            f"{per_pass / own_s:>13.2f} {peak:>8.0f}"
        )
