"""Multibody virtual experiment: agreement with the linear 7-DOF simulator, lift-off, and speed.

``python -m benchmarks multibody``. For ISO classes A, B, C (harmonic roads, 80 km/h, 10 s) it
prints the relative RMS difference of the body accelerations [z5'', roll'', pitch''] between the
MuJoCo model and the exact linear simulator on the same road, both tyre models; for classes D-F
the lift-off tyre's time off the road and its departure from the linear model; and the
real-time factor of the multibody run against the linear simulator's, measured in the same run.
"""

from __future__ import annotations

import time

import numpy as np

from road_id.model.iso8608 import class_gd_n0
from road_id.model.multibody import simulate_multibody_drive
from road_id.model.road import make_profile
from road_id.model.simulation import simulate_drive
from road_id.model.vehicle import load_vehicle

SPEED_MPS = 80.0 / 3.6
DURATION_S = 10.0
SETTLE = 500  # samples skipped at the start (both models start at rest on q(0))


def _rel(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.sqrt(np.mean((a[SETTLE:] - b[SETTLE:]) ** 2, axis=0)) / np.sqrt(
        np.mean(b[SETTLE:] ** 2, axis=0)
    )


def _fmt(values: np.ndarray) -> str:
    return "[" + ", ".join(f"{100 * v:6.2f}%" for v in values) + "]"


def main() -> None:
    """Run the multibody and linear drives per class and print agreement, lift-off and speed."""
    vehicle = load_vehicle()
    print(
        f"micro car, 80 km/h, {DURATION_S:.0f} s drives, 1 kHz samples, RK4 at 0.5 ms; "
        "body-acc relative RMS difference vs the linear model [z5'', roll'', pitch'']"
    )
    rtf_mb, rtf_lin = [], []
    for cls, seed in (("A", 1), ("B", 2), ("C", 3), ("D", 4), ("E", 5), ("F", 6)):
        road = make_profile(
            class_gd_n0(cls), DURATION_S * SPEED_MPS + 50.0, method="harmonic", seed=seed
        )
        start = time.perf_counter()
        linear = simulate_drive(vehicle, road, SPEED_MPS, duration_s=DURATION_S)
        rtf_lin.append(DURATION_S / (time.perf_counter() - start))
        point = simulate_multibody_drive(
            vehicle, road, SPEED_MPS, duration_s=DURATION_S, tyre_model="point"
        )
        rtf_mb.append(point.real_time_factor)
        line = f"  class {cls}: point {_fmt(_rel(point.body_acc_true, linear.body_acc_true))}"
        if cls in "DEF":
            lift = simulate_multibody_drive(
                vehicle, road, SPEED_MPS, duration_s=DURATION_S, tyre_model="lift_off"
            )
            line += (
                f"  lift_off {_fmt(_rel(lift.body_acc_true, linear.body_acc_true))}"
                f"  off-road {100 * lift.lift_off_fraction.mean():.1f}% of the time,"
                f" {int(lift.lift_off_events.sum())} lift-offs"
            )
        else:
            line += f"  (min tyre force {point.tyre_force_n.min():.0f} N)"
        print(line)
    mb, lin = float(np.median(rtf_mb)), float(np.median(rtf_lin))
    print(
        f"  real-time factor: multibody {mb:.1f}x, linear exact simulator {lin:.0f}x "
        f"(multibody / linear = {mb / lin:.2e})"
    )
