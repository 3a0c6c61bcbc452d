"""The kalman identifier's ``road-id evaluate --quick`` cases, exact against fast filter.

Each held-out case of :func:`road_id.evaluation.evaluate.plan` (quick grid, kalman only) is
identified twice on the same drive through the project's own path (``run_case``): with the
time-stepped filter (``KalmanConfig(steady_state=False)``) and with the default distance-stepped
one. Prints both wall times and the relative RMS errors (0.5-30 m band) with their difference.
"""

from __future__ import annotations

import time
from dataclasses import replace

import road_id.identification.model_based as model_based
from road_id.evaluation.evaluate import plan, run_case, simulate_case
from road_id.model.vehicle import load_vehicle


def main() -> None:
    """Print exact and fast results of every quick kalman case."""
    vehicle = load_vehicle()
    original = model_based.KalmanConfig
    for case in plan(("kalman",), quick=True):
        drive = simulate_case(vehicle, case)
        runs = []
        for exact in (True, False):
            if exact:
                model_based.KalmanConfig = lambda **kw: replace(original(**kw), steady_state=False)
            try:
                start = time.perf_counter()
                result, _, _ = run_case(vehicle, case, {}, drive)
                runs.append((result.scores, time.perf_counter() - start))
            finally:
                model_based.KalmanConfig = original
        parts = []
        for track, score in runs[0][0].items():
            if isinstance(score, dict) and "relative_rms_error" in score:
                e0 = score["relative_rms_error"]
                e1 = runs[1][0][track]["relative_rms_error"]
                parts.append(f"{track} {e0:.4f} -> {e1:.4f} ({e1 - e0:+.4f})")
        print(
            f"{case.label:6s} {case.speed_kmh:4.0f} km/h {case.road_class} noise {case.noise:.2f} "
            f"roll {case.use_roll!s:5s} {case.source}: exact {runs[0][1]:.1f} s, fast "
            f"{runs[1][1]:.1f} s; {', '.join(parts)}"
        )


if __name__ == "__main__":
    main()
