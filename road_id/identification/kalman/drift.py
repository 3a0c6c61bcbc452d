"""Whether a speed drifts slowly enough for the smoother's scheduled steady states.

The distance-stepped smoother (:mod:`.distance_smoother`) runs on the steady state of the
scheduled bin nearest to the speed only while the speed changes slowly: the exact filter's
covariance lags the speed by the filter's memory (about 90 m), and the steady state is
speed-sensitive, so faster changes run the exact time-varying filter. The change is read from
the smoothed speed over the last ``ACCEL_STEPS`` steps, which an odometer's jitter hardly
moves. See ``docs/identifiers/kalman.md`` (Throughput, gain scheduling).
"""

from __future__ import annotations

from collections import deque

ACCEL_STEPS = 128  # steps over which the speed's change is measured (from the smoothed speed)
MAX_SCHEDULED_ACCEL_MPS2 = 0.1  # a speed changing faster than this runs the exact filter


def calm_speed(speeds: deque, time_s: float, speed_mps: float) -> bool:
    """Whether the smoothed speed changes by at most ``MAX_SCHEDULED_ACCEL_MPS2``.

    Measured since the oldest of the last ``ACCEL_STEPS`` steps ``speeds`` ((time s, speed
    m/s)); False until there are that many.
    """
    if len(speeds) < ACCEL_STEPS:
        return False
    t0, u0 = speeds[0]
    return abs(speed_mps - u0) <= MAX_SCHEDULED_ACCEL_MPS2 * (time_s - t0)
