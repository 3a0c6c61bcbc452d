"""Simulator speed: exact modal/FOH batch path and the streaming step, against scipy's solve_ivp.

Prints steps per second of each and the ratios against solve_ivp (LSODA, rtol 1e-6), all measured
in this run on the same road input. Targets: batch >= 1e6 steps/s and >= 500x solve_ivp.
"""

from __future__ import annotations

import time

import numpy as np
from scipy.integrate import solve_ivp

from benchmarks._timing import best_time
from road_id.model.road import make_profile, wheel_inputs
from road_id.model.simulation import Simulator
from road_id.model.vehicle import load_vehicle, state_space, static_deflection


def main() -> None:
    """Time batch and streaming simulation against solve_ivp (same run) and print steps/s."""
    car = load_vehicle()
    rate = 1000.0
    u = 80 / 3.6
    n_batch = 1_000_000
    road = make_profile(256e-6, n_batch / rate * u + 20, seed=1, x0_m=-10)
    x = np.arange(n_batch) / rate * u
    q = wheel_inputs(road, x + car.wheelbase_m, car.wheelbase_m)

    t_batch = best_time(lambda: Simulator(car, 1 / rate, q[0]).advance(q[1:]))
    batch_sps = (n_batch - 1) / t_batch

    n_step = 20_000
    sim = Simulator(car, 1 / rate, q[0])
    start = time.perf_counter()
    for row in q[1:n_step]:
        sim.step(row)
    step_sps = (n_step - 1) / (time.perf_counter() - start)

    n_ivp = 2_000  # 2 s of driving
    ss = state_space(car)
    t = np.arange(n_ivp) / rate
    slopes = np.diff(q[:n_ivp], axis=0) * rate

    def rhs(time_s, state):
        k = min(int(time_s * rate), n_ivp - 2)
        return ss.A @ state + ss.Bq @ (q[k] + slopes[k] * (time_s - t[k])) + ss.Bqd @ slopes[k]

    x0 = np.concatenate([static_deflection(car, q[0]), np.zeros(7)])
    t_ivp = best_time(
        lambda: solve_ivp(rhs, (0, t[-1]), x0, method="LSODA", t_eval=t, rtol=1e-6, atol=1e-9),
        repeat=1,
        warmup=False,
    )
    ivp_sps = (n_ivp - 1) / t_ivp
    print(f"   solve_ivp LSODA (baseline)   {ivp_sps:12,.0f} steps/s")
    print(
        f"   streaming Simulator.step     {step_sps:12,.0f} steps/s   "
        f"{step_sps / ivp_sps:8.1f}x solve_ivp"
    )
    print(
        f"   batch Simulator.advance      {batch_sps:12,.0f} steps/s   "
        f"{batch_sps / ivp_sps:8.1f}x solve_ivp"
        f"   (target >= 1,000,000 steps/s and >= 500x)"
    )
