"""Segment-end positions from GPS and odometry: error against the true route position.

Drives of the whole default route (5.0 km at 80 km/h, odometry 50 Hz, exact) with the simulator's
default GPS (``GpsModel()``: 10 Hz, 2.5 m wandering over 30 s plus 0.5 m white per axis), one
noise seed per drive. Every 100 m segment end is placed as the ``road_identifier`` node places
it, with its :class:`road_id.nodes.fix_track.FixTrack` (fed the fixes and odometry as they come,
keeping the last 300 s): when the segment completes, that is with the fixes up to ``latency``
after the vehicle passed the end (the default identifier's latency is about 12 s,
``grnn-lowlatency``'s about 1 s). Error: horizontal distance (m) from the
placed position to the route's position at the end's distance. Also the CPU cost (ms) of placing
one 5.5 m live stretch (55 points), which the node pays every 0.25 s.

``python -m benchmarks positions``
"""

from __future__ import annotations

import time

import numpy as np

from road_id.io.route import read_route
from road_id.model.route import GpsModel, gps_fixes
from road_id.nodes.fix_track import KEEP_S, FixTrack

SPEED_MPS = 80 / 3.6
SEEDS = range(20)
LATENCIES_S = (12.0, 1.0)
CASES = (
    ("raw", {"method": "raw"}),
    ("local 25 m", {"method": "local", "window_m": 25.0}),
    ("local 50 m", {"method": "local", "window_m": 50.0}),
    ("local 100 m", {"method": "local", "window_m": 100.0}),
    ("route", {"method": "route"}),
)
GAP_S = 3.0


def _errors(route, latency_s: float) -> dict[str, np.ndarray]:
    """Horizontal errors (m) of every segment end of every seed, per case.

    Each case is the node's own :class:`FixTrack`, fed fixes and odometry as the drive goes on
    and asked for a segment end ``latency_s`` after the vehicle passed it.
    """
    out: dict[str, list[float]] = {name: [] for name, _ in CASES}
    duration = route.length_m / SPEED_MPS
    odom_t = np.arange(0.0, duration, 0.02)
    ends = np.arange(100.0, route.length_m - 100.0, 100.0)
    for seed in SEEDS:
        t, lat, lon = gps_fixes(route, odom_t, SPEED_MPS * odom_t, GpsModel(), seed=1000 + seed)
        tracks = {
            name: FixTrack(GAP_S, route=route if kwargs["method"] == "route" else None, **kwargs)
            for name, kwargs in CASES
        }
        i = j = 0
        for end in ends:
            now = end / SPEED_MPS + latency_s
            for track in tracks.values():
                for k in range(i, np.searchsorted(odom_t, now, "right")):
                    track.add_odometry(odom_t[k], SPEED_MPS * odom_t[k])
                for k in range(j, np.searchsorted(t, now, "right")):
                    track.add_fix(t[k], lat[k], lon[k])
            i, j = np.searchsorted(odom_t, now, "right"), np.searchsorted(t, now, "right")
            true_e, true_n = route.plane_at(end)
            for name, track in tracks.items():
                e, n = route.to_plane(*track.position_at([end]))
                out[name].append(float(np.hypot(e[0] - true_e, n[0] - true_n)))
    return {k: np.array(v) for k, v in out.items()}


def _stretch_cost_ms(route) -> dict[str, float]:
    """CPU (ms) of the node's FixTrack placing one live stretch of 55 points (300 s of fixes)."""
    odom_t = np.arange(0.0, KEEP_S, 0.02)
    t, lat, lon = gps_fixes(route, odom_t, SPEED_MPS * odom_t, GpsModel(), seed=1)
    x = SPEED_MPS * (KEEP_S - 12.0) + np.arange(55) * 0.1
    cost = {}
    for name, kwargs in CASES:
        track = FixTrack(GAP_S, route=route if kwargs["method"] == "route" else None, **kwargs)
        for k in range(odom_t.size):
            track.add_odometry(odom_t[k], SPEED_MPS * odom_t[k])
        for k in range(t.size):
            track.add_fix(t[k], lat[k], lon[k])
        start = time.process_time()
        for _ in range(20):
            track.place(x)
        cost[name] = 1e3 * (time.process_time() - start) / 20
    return cost


def main() -> None:
    """Print RMS / 95th percentile / max error per case and latency, and the stretch cost."""
    route = read_route("default")
    print(
        f"default route {route.length_m:.0f} m at {3.6 * SPEED_MPS:.0f} km/h, {len(SEEDS)} GPS "
        f"seeds, GpsModel() {GpsModel().horizontal_rms_m:.2f} m horizontal RMS per fix"
    )
    for latency in LATENCIES_S:
        errors = _errors(route, latency)
        print(f"  segment ends placed {latency:g} s after the vehicle passed them:")
        for name, e in errors.items():
            rms, p95 = np.sqrt(np.mean(e**2)), np.percentile(e, 95)
            print(
                f"    {name:12s} RMS {rms:.2f} m, 95 % {p95:.2f} m, max {e.max():.2f} m  "
                f"({e.size} ends)"
            )
    cost = _stretch_cost_ms(route)
    print(
        "  CPU per live stretch of 55 points, 300 s of fixes kept (ms): "
        + ", ".join(f"{k} {v:.2f}" for k, v in cost.items())
    )


if __name__ == "__main__":
    main()
