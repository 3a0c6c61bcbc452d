"""What the ``road_identifier`` node publishes: profile clouds, roughness rows, diagnostics.

A mixin of :class:`road_id.nodes.road_identifier.RoadIdentifier`: it reads the node's state
(identifier, counters, parameters) and owns nothing of its own.
"""

from __future__ import annotations

import time
import warnings

import numpy as np

from msg_adapters import (
    RoughnessSegment,
    StatusSpec,
    diagnostic_array,
    profile_to_cloud,
    roughness_to_msg,
)
from road_id.nodes.common.health import IdentifierHealth, IdentifierLimits, identifier_status
from road_id.roughness import RoughnessWarning


class IdentifierOutputs:
    """Publishing for the road identifier node (profile, ``road/roughness``, ``/diagnostics``)."""

    def _publish_tail(self) -> None:
        """Publish what the identifier still holds: before a reset and when the node stops."""
        latest = self.identifier.last_time_s
        if latest is None:
            return
        try:
            tail = self.identifier.flush()
        except Exception as exc:  # logged and diagnosed like any identification failure
            self.counts["errors"] += 1
            self.last_error = f"{type(exc).__name__}: {exc}"
            self.get_logger().error(f"could not publish the identifier's last stretch: {exc!r}")
            return
        for est in tail:
            self._publish(est, latest)

    def _publish(self, est, latest_t: float) -> None:
        if len(est) == 0:
            return
        stamp = int(round(latest_t * 1e9))
        half = self.vehicle.track_m / 2
        # One message per run of points placed alike (module road_identifier_position).
        for points, columns in self.profile_positions(est.distance_m):
            self.pub_profile.publish(
                profile_to_cloud(
                    stamp,
                    est.distance_m[points],
                    est.left_m[points],
                    est.right_m[points],
                    half,
                    np.maximum(est.sigma_left_m[points], 0),
                    np.maximum(est.sigma_right_m[points], 0),
                    frame_id=self.p["frame_id"],
                    **columns,
                )
            )
        self.counts["published"] += 1
        self.last_output_wall = time.monotonic()
        self.published_points += len(est)
        self.latency_s.append(latest_t - float(est.time_s[-1]))
        rows = self._push_roughness(est)
        if rows:
            segs = [
                RoughnessSegment(
                    start_m=r.start_m,
                    end_m=r.end_m,
                    track=r.track,
                    iri_m_per_km=r.iri_m_per_km,
                    gd_n0_m3=r.gd_n0_m3,
                    iso_class=r.iso_class,
                    level="OK" if r.valid_fraction >= 0.999 else "WARN",
                    note=""
                    if r.valid_fraction >= 0.999
                    else f"{100 * (1 - r.valid_fraction):.0f} % of the segment missing",
                    **self.segment_position(r.start_m, r.end_m),
                )
                for r in rows
            ]
            self.pub_roughness.publish(roughness_to_msg(stamp, segs))

    def _push_roughness(self, est) -> list:
        """Segment rows on the odom-frame distance grid, placed by the profile's distances.

        One stream for the node's life: a hole stays a hole and a reset (distance going back or
        far ahead) closes the open segment as partial (road_id.roughness.streaming).
        """
        tracks = (
            {"left": est.left_m, "right": est.right_m}
            if self.identifier.use_roll
            else {"single": est.avg_m}
        )
        if self.roughness is None:
            self.roughness = self._make_roughness()
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", RoughnessWarning)
            rows = self.roughness.push(tracks, est.distance_m)
        for w in caught:
            if issubclass(w.category, RoughnessWarning):
                self.counts["segments_dropped"] += 1
                self.get_logger().warning(
                    f"road/roughness: {w.message}", throttle_duration_sec=5.0
                )
        return rows

    def health(self, now: float | None = None) -> tuple[IdentifierHealth, dict[str, int]]:
        """Return the last period, for :func:`identifier_status`; advances the window."""
        now = time.monotonic() if now is None else now
        delta, dt = self._window.advance(self.counts, now)
        since_output = None
        if self.feeding_since_wall is not None:
            since_output = now - max(self.feeding_since_wall, self.last_output_wall or -np.inf)
        backlog = 0.0
        if (
            self.newest_input_t is not None
            and self.identified_t is not None
            and self.feeding_since_wall
        ):
            backlog = max(0.0, self.newest_input_t - self.identified_t)
        h = IdentifierHealth(
            window_s=dt,
            counts=delta,
            waiting_for_odometry=self.uses_odometry and self.odom is None,
            odometry_age_s=self.odometry_age_s(),
            odometry_stale_s=float(self.p["odom_stale_s"]),
            since_output_s=since_output,
            output_limit_s=(
                self.identifier.latency_s
                + float(self.p["update_period_s"])
                + float(self.p["output_margin_s"])
            ),
            backlog_s=backlog,
            out_of_distribution=float(self.identifier.stats.out_of_distribution),
            lift_off=float(self.identifier.stats.lift_off),
            last_error=self.last_error,
            last_reset=self.last_reset,
            rate_fault=self.rate_gate.fault,
            fix_age_s=self.fix_age_s(),
            fix_stale_s=float(self.p["fix_gap_s"]),
        )
        return h, delta

    def _publish_diagnostics(self, now: float | None = None) -> None:
        h, delta = self.health(now)
        level, message = identifier_status(
            h, IdentifierLimits(rejected_share_warn=float(self.p["rejected_share_warn"]))
        )
        # One call site per severity: rclpy's throttled logging refuses a changed severity.
        if level == "ERROR":
            self.get_logger().error(message, throttle_duration_sec=5.0)
        elif level == "WARN":
            self.get_logger().warning(message, throttle_duration_sec=5.0)
        self.status = (level, message)
        cb = np.array(self.callback_s) if self.callback_s else np.zeros(1)
        up = np.array(self.update_s) if self.update_s else np.zeros(1)
        values = {
            **self.counts,
            "input_rate_hz": delta["received"] / h.window_s,
            "measured_input_rate_hz": self.rate_gate.rate_hz or "n/a",
            "method": self.identifier.method,
            "callback_p50_ms": 1e3 * float(np.percentile(cb, 50)),
            "callback_p99_ms": 1e3 * float(np.percentile(cb, 99)),
            "update_p50_ms": 1e3 * float(np.percentile(up, 50)),
            "update_p99_ms": 1e3 * float(np.percentile(up, 99)),
            "estimate_latency_s": float(np.median(self.latency_s)) if self.latency_s else 0.0,
            "backlog_s": h.backlog_s,
            "odometry_age_s": h.odometry_age_s if h.odometry_age_s is not None else "n/a",
            "fixes": self.fixes.received,
            "fix_age_s": h.fix_age_s if h.fix_age_s is not None else "n/a",
            "out_of_distribution_share": float(self.identifier.stats.out_of_distribution),
            "lift_off_share": float(self.identifier.stats.lift_off),
            "profile_points": self.published_points,
            "cpu_share": (time.process_time() - self._cpu0[0])
            / max(1e-9, time.monotonic() - self._cpu0[1]),
        }
        self.pub_diag.publish(
            diagnostic_array(
                self.get_clock().now().nanoseconds,
                [
                    StatusSpec(
                        name="road_id: road_identifier",
                        hardware_id="road_id",
                        level=level,
                        message=message,
                        values=values,
                    ),
                    *self.calibration_statuses(),
                ],
            )
        )
