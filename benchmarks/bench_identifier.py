"""Identifier cost, offline and online (the road_identifier node's core), per method.

A 60 s, 1 kHz drive (80 km/h, class C, 5 % noise). For each method in :data:`METHODS`: offline
CPU per output sample and real-time factor (seconds of driving per CPU second); online update
p50/p99 and CPU share at 1 kHz (what the node spends on identification), and the live latency.
The baseline measured in the same run is the linear ridge filter: ratios are CPU relative to
it. Default models are trained on first use (cached).
"""

from __future__ import annotations

import time

import numpy as np

from road_id.identification.identify import build_identifier
from road_id.identification.online import OnlineIdentifier
from road_id.model.simulation import DriveStream
from road_id.model.vehicle import load_vehicle
from road_id.signals import from_body

CHUNK = 20  # samples per push: what the node batches at 1 kHz
METHODS = ("ridge", "grnn", "grnn-lowlatency", "kalman", "grnn-smoother")


def _online(identifier: OnlineIdentifier, chunk) -> tuple[np.ndarray, int]:
    times, n_out = [], 0
    for start in range(0, len(chunk.time_s), CHUNK):
        sl = slice(start, start + CHUNK)
        t0 = time.perf_counter()
        out = identifier.push(chunk.time_s[sl], chunk.speed_mps[sl], chunk.body_acc[sl])
        times.append(time.perf_counter() - t0)
        n_out += sum(len(o) for o in out)
    return np.array(times), n_out


def main() -> None:
    """Time the identifiers offline and online on one drive and print the figures."""
    car = load_vehicle()
    stream = DriveStream(car, 80 / 3.6, noise=0.05, seed=99, length_m=60 * 80 / 3.6)
    chunk = stream.next_chunk(stream.total_samples)
    m = from_body(chunk.time_s, chunk.speed_mps, chunk.body_acc[:, 0], chunk.body_acc[:, 2])
    duration = float(chunk.time_s[-1])
    print(f"   drive: {duration:.0f} s at 1 kHz, 80 km/h, class C, 5 % noise")
    base = None
    for method in METHODS:
        identifier = build_identifier(car, method=method)
        t0 = time.process_time()
        est = identifier.estimate(m)
        cpu = time.process_time() - t0
        online = OnlineIdentifier(identifier, 1000.0)
        per_push, n_out = _online(online, chunk)
        latency = identifier.stream(1000.0, 0.1, 0.5).latency_s(80 / 3.6)
        base = base or per_push.sum()
        updates = per_push[per_push > 1e-3]
        print(
            f"   {method:15s} offline {1e6 * cpu / len(est):7.1f} us/sample, "
            f"real-time factor {duration / cpu:6.0f}x | "
            f"online update p50 {1e3 * np.percentile(updates, 50):6.2f} ms "
            f"p99 {1e3 * np.percentile(updates, 99):6.2f} ms,"
            f" CPU share {per_push.sum() / duration:6.1%}, "
            f"{1e6 * per_push.sum() / max(n_out, 1):6.1f} us per "
            f"output sample, {per_push.sum() / base:5.2f}x ridge, latency {latency:4.1f} s"
        )
