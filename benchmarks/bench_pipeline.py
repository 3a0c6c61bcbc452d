"""The three-process pipeline at 1 kHz in real time: the identifier's latency and CPU share.

Runs ``road-id demo`` for 30 s of driving (real time) and reads the identifier's own figures from
the ``/diagnostics`` it published into the bag: per-message callback time p50/p99, the sliding-
window update time p50/p99 (every 0.25 s, inside a callback), and its CPU share. The baseline is
the real-time budget measured in the same run: CPU share is identifier CPU seconds per wall second.
"""

from __future__ import annotations

import tempfile
from pathlib import Path


def main() -> None:
    """Run a 30 s demo and print the identifier's timing figures from its last diagnostics."""
    from msg_adapters import diagnostic_values
    from road_id.cli.demo_run import DemoConfig, run_demo
    from road_id.io.bags import read_topic_arrays

    with tempfile.TemporaryDirectory() as tmp:
        run_demo(
            DemoConfig(length_m=30 * 80 / 3.6, time_scale=1.0, bags_dir=Path(tmp), name="bench"),
            say=lambda *_: None,
        )
        last = [
            diagnostic_values(m) for _, m in read_topic_arrays(Path(tmp) / "bench", "/diagnostics")
        ][-1]
    d = last["road_id: road_identifier"]
    f = {k: float(v) for k, v in d.items() if k not in ("method",)}
    print(
        f"   identifier ({d['method']}): received {int(f['received'])} IMU messages, published "
        f"{int(f['published'])} profile stretches, "
        f"estimate latency {f['estimate_latency_s']:.2f} s"
    )
    print(
        f"   per-message callback   p50 {f['callback_p50_ms']:7.3f} ms   "
        f"p99 {f['callback_p99_ms']:7.3f} ms"
        f"   (target p99 <= 5 ms)"
    )
    print(
        f"   sliding-window update  p50 {f['update_p50_ms']:7.3f} ms   "
        f"p99 {f['update_p99_ms']:7.3f} ms"
        f"   (every 0.25 s)"
    )
    print(
        f"   CPU share {f['cpu_share']:.1%} of one core "
        f"(ratio to the real-time budget: {f['cpu_share']:.3f})"
    )
