"""Training time of the default models, per learned method.

What a user waits for on first use with a new car: the default model for the micro car (body
layout, 1 kHz, no roll) trained with each method's default spec (the cache is not used). The
baseline measured in the same run is ``ridge`` (one linear filter per speed): ratios are wall
time relative to it. Costly (minutes on one core).
"""

from __future__ import annotations

import time

from road_id.identification.training import TrainingSpec, train
from road_id.model.vehicle import load_vehicle

METHODS = ("ridge", "grnn", "grnn-lowlatency", "grnn-smoother")


def main() -> None:
    """Train each method's default model once and print wall and CPU time."""
    car = load_vehicle()
    base = None
    for method in METHODS:
        spec = TrainingSpec.for_method(method)
        wall, cpu = time.perf_counter(), time.process_time()
        model = train(car, spec)
        wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
        base = base or wall
        print(
            f"   {method:15s} {wall:7.1f} s wall, {cpu:7.1f} s CPU, {wall / base:5.2f}x ridge "
            f"({len(model.seeds)} drives, speeds {spec.speeds_kmh[0]:g}-"
            f"{spec.speeds_kmh[-1]:g} km/h, {spec.length_m:g} m each)"
        )
