"""Diagnostic levels that mean something: what each node reports on ``/diagnostics``, and why.

Pure functions of counters over the last diagnostics period (no rclpy), so every rule is
tested directly. The node turns the (level, message) into a ``diagnostic_msgs/DiagnosticStatus``;
the message names every reason found, worst first.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

LEVEL_RANK = {"OK": 0, "WARN": 1, "ERROR": 2}


class CounterWindow:
    """Differences of cumulative counters between two diagnostics ticks (rates at any rate)."""

    def __init__(self, counts: Mapping[str, int], now_s: float) -> None:
        self._prev = dict(counts)
        self._t = now_s

    def advance(self, counts: Mapping[str, int], now_s: float) -> tuple[dict[str, int], float]:
        """Return (counts since the last call, seconds since it).

        A restarted counter counts from 0.
        """
        delta = {
            k: v - self._prev.get(k, 0) if v >= self._prev.get(k, 0) else v
            for k, v in counts.items()
        }
        dt = max(now_s - self._t, 1e-9)
        self._prev, self._t = dict(counts), now_s
        return delta, dt


@dataclass(frozen=True)
class IdentifierLimits:
    """Thresholds of :func:`identifier_status`.

    Attributes:
        rejected_share_warn: WARN when NaN/Inf samples exceed this share of those received (any
            sample beyond the sensor's full scale is a WARN: no working sensor reports one).
        gap_share_warn: WARN when bridged (missing) samples exceed this share of the sample grid.
        errors_for_error: identification errors within one period that make it ERROR (fewer: WARN).
        behind_warn_s: WARN when identification lags the newest accepted sample by more (s).
    """

    rejected_share_warn: float = 0.01
    gap_share_warn: float = 0.01
    errors_for_error: int = 3
    behind_warn_s: float = 1.0


@dataclass(frozen=True)
class IdentifierHealth:
    """What the road_identifier saw during the last diagnostics period (counts are per period).

    ``odometry_age_s``: how much older the newest odometry is than the newest IMU sample (s),
    None when odometry is not used or not seen yet. ``since_output_s``: wall seconds without a
    published profile while road output is expected (moving, fed), None when none is expected.
    """

    window_s: float
    counts: Mapping[str, int]
    waiting_for_odometry: bool = False
    odometry_age_s: float | None = None
    odometry_stale_s: float = 0.5
    since_output_s: float | None = None
    output_limit_s: float = 5.0
    backlog_s: float = 0.0
    out_of_distribution: float = 0.0
    lift_off: float = 0.0  # share of the latest stretch with a tyre probably in the air
    last_error: str = ""
    last_reset: str = ""
    rate_fault: str = ""  # why the input's measured rate was refused ("": it was not)
    fix_age_s: float | None = None  # newest GPS fix vs newest input (s); None: no fix ever
    fix_stale_s: float = 3.0


def _worst(reasons: list[tuple[str, str]]) -> tuple[str, str]:
    if not reasons:
        return "OK", "identifying"
    reasons.sort(key=lambda r: -LEVEL_RANK[r[0]])
    return reasons[0][0], "; ".join(text for _, text in reasons)


def identifier_status(
    h: IdentifierHealth, limits: IdentifierLimits = IdentifierLimits()
) -> tuple[str, str]:
    """(level, message) for the road_identifier's last period; OK only when nothing is wrong."""
    c = h.counts
    reasons: list[tuple[str, str]] = []
    received = c.get("received", 0)
    errors = c.get("errors", 0)
    if errors:
        level = "ERROR" if errors >= limits.errors_for_error else "WARN"
        reasons.append(
            (level, f"{errors} identification error(s) in {h.window_s:.1f} s: {h.last_error}")
        )
    if h.since_output_s is not None and h.since_output_s > h.output_limit_s:
        reasons.append(
            (
                "ERROR",
                f"no road output for {h.since_output_s:.1f} s (latency plus margin "
                f"{h.output_limit_s:.1f} s)",
            )
        )
    if h.rate_fault:
        reasons.append(("ERROR", f"not identifying: {h.rate_fault}"))
    if h.waiting_for_odometry:
        reasons.append(("WARN", "waiting for odometry; no road output"))
    elif h.odometry_age_s is not None and h.odometry_age_s > h.odometry_stale_s:
        reasons.append(
            (
                "WARN",
                f"odometry stale: newest is {h.odometry_age_s:.2f} s older than the IMU "
                f"(limit {h.odometry_stale_s:.2f} s); no road output until it resumes",
            )
        )
    if h.fix_age_s is not None and h.fix_age_s > h.fix_stale_s:
        reasons.append(
            (
                "WARN",
                f"GPS fixes stale: newest is {h.fix_age_s:.1f} s older than the input (limit "
                f"{h.fix_stale_s:.1f} s); road/roughness segments carry no coordinates meanwhile",
            )
        )
    if received == 0:
        reasons.append(("WARN", f"no input in the last {h.window_s:.1f} s"))
    else:
        invalid, implausible = c.get("invalid", 0), c.get("implausible", 0)
        # Beyond full scale no sensor can read: a fault whatever its share. NaN/Inf: above a share.
        if implausible or invalid > limits.rejected_share_warn * received:
            reasons.append(
                (
                    "WARN",
                    f"{invalid + implausible} of {received} samples rejected ({invalid} "
                    f"NaN/Inf, {implausible} beyond the sensor range)",
                )
            )
        bridged = c.get("bridged", 0)
        if bridged > limits.gap_share_warn * (received + bridged):
            reasons.append(
                ("WARN", f"{bridged} samples missing from the input (gaps bridged as masked)")
            )
    dropped = c.get("dropped", 0) + c.get("out_of_order", 0)
    if dropped > limits.rejected_share_warn * max(received, 1):
        reasons.append(
            (
                "WARN",
                f"{c.get('dropped', 0)} samples dropped, {c.get('out_of_order', 0)} out of order",
            )
        )
    if c.get("resets", 0):
        reasons.append(("WARN", f"{c['resets']} reset(s): {h.last_reset}"))
    if h.backlog_s > limits.behind_warn_s:
        reasons.append(
            ("WARN", f"identification is falling behind the input by {h.backlog_s:.1f} s")
        )
    if h.out_of_distribution > 0.05:
        reasons.append(
            ("WARN", f"{100 * h.out_of_distribution:.0f} % of the input outside the training data")
        )
    if h.lift_off > 0.05:
        reasons.append(
            (
                "WARN",
                f"a tyre probably off the road on {100 * h.lift_off:.0f} % of the latest stretch: "
                "the linear car model does not hold there (sigma raised)",
            )
        )
    return _worst(reasons)


def simulator_status(
    real_time_factor: float,
    time_scale: float,
    lag_s: float,
    lag_warn_s: float = 0.25,
    finished: bool = False,
) -> tuple[str, str]:
    """(level, message) for the vehicle_simulator: WARN when it falls behind its requested pace."""
    if finished:  # real_time_factor: over the whole drive
        text = (
            f"drive finished at {real_time_factor:.2f}x real time overall "
            f"(requested {time_scale:g}x)"
        )
        if lag_s > lag_warn_s:
            return "WARN", f"{text}, {lag_s:.2f} s behind schedule at the end"
        return "OK", text
    if lag_s > lag_warn_s:
        return "WARN", (
            f"falling behind real time: {real_time_factor:.2f}x over the last period for "
            f"the requested {time_scale:g}x, {lag_s:.2f} s behind schedule"
        )
    return "OK", f"publishing at {real_time_factor:.2f}x real time"
