"""Simulated time: ``rosgraph_msgs/Clock`` <-> integer nanoseconds.

A node driving ``use_sim_time`` publishes one Clock message per step on ``/clock``;
the stamp is the simulated time in nanoseconds since the simulation's epoch.
"""

from __future__ import annotations

from rosgraph_msgs.msg import Clock

from msg_adapters.time import from_ns, to_ns

__all__ = ["clock_msg", "clock_to_ns"]


def clock_msg(ns: int) -> Clock:
    """``rosgraph_msgs/Clock`` whose ``clock`` is ``ns`` nanoseconds (int)."""
    return Clock(clock=from_ns(ns))


def clock_to_ns(msg: Clock) -> int:
    """Return the simulated time of a ``rosgraph_msgs/Clock`` in nanoseconds (int)."""
    return to_ns(msg.clock)
