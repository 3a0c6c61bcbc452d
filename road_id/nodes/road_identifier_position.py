"""The ``road_identifier`` node's optional ``fix``: the road profile and segments on the Earth.

A mixin of :class:`road_id.nodes.road_identifier.RoadIdentifier`. With odometry (``speed_kmh``
0, the default) the node subscribes to ``fix`` (sensor_msgs/NavSatFix, REP 145 style, see
:mod:`msg_adapters.navsatfix`); each fix is tied to the odometry distance at its stamp
(:class:`road_id.nodes.fix_track.FixTrack`) and fused with it (``position_method``: a local fit
over ``position_window_m`` by default, snapped onto ``route`` when one is given). Each
``road/profile`` point gets ``lat_deg``/``lon_deg`` (and ``route_m`` with a route) where fixes
cover it, and each ``road/roughness`` segment ``start_lat_deg``/``start_lon_deg`` and
``end_lat_deg``/``end_lon_deg`` (and ``start_route_m``/``end_route_m`` with a route) where fixes
cover that end: never across an outage of more than ``fix_gap_s``. With a fixed speed there is
no odometry distance to tie fixes to, and no subscription.
"""

from __future__ import annotations

import math

import numpy as np
from sensor_msgs.msg import NavSatFix

from msg_adapters.navsatfix import fixes_from_msgs
from road_id.errors import UserError
from road_id.io.route import read_route
from road_id.nodes.fix_track import FixTrack


class IdentifierPosition:
    """The ``fix`` subscription and the coordinates of profile points and segments."""

    def _load_route(self) -> None:
        """Read the ``route`` parameter's route (before the identifier: a bad one fails fast)."""
        self.route = None
        if self.p["route"]:
            try:
                self.route = read_route(str(self.p["route"]))
            except UserError as exc:
                raise UserError(f"road_identifier: parameter route: {exc}") from None

    def _setup_position(self, qos) -> None:
        route = self.route
        method = str(self.p["position_method"])
        if method == "auto":
            method = "route" if route is not None else "local"
        self.fixes = FixTrack(
            float(self.p["fix_gap_s"]),
            method=method,
            window_m=float(self.p["position_window_m"]),
            route=route,
        )
        if self.uses_odometry:
            self.create_subscription(NavSatFix, "fix", self._on_fix, qos)

    def _on_fix(self, msg: NavSatFix) -> None:
        batch = fixes_from_msgs([msg])  # drops a fix without a position
        if len(batch):
            self.fixes.add_fix(batch.stamp_ns[0] * 1e-9, batch.lat_deg[0], batch.lon_deg[0])

    def fix_age_s(self) -> float | None:
        """How much older the newest fix is than the newest input sample (s); None before any."""
        newest = self.fixes.newest_fix_s
        if newest is None or self.newest_input_t is None:
            return None
        return self.newest_input_t - newest

    def segment_position(self, start_m: float, end_m: float) -> dict[str, float]:
        """``start_lat_deg`` ... ``end_lon_deg`` of the ends that fixes cover (may be empty).

        With a route also ``start_route_m`` / ``end_route_m`` where the route places that end.
        """
        placed = self.fixes.place([start_m, end_m])
        out: dict[str, float] = {}
        for i, end in enumerate(("start", "end")):
            lat, lon, along = placed.lat_deg[i], placed.lon_deg[i], placed.route_m[i]
            if math.isfinite(lat) and math.isfinite(lon):
                out[f"{end}_lat_deg"], out[f"{end}_lon_deg"] = float(lat), float(lon)
                if math.isfinite(along):
                    out[f"{end}_route_m"] = float(along)
        return out

    def profile_positions(self, distance_m: np.ndarray) -> list[tuple[slice, dict]]:
        """Split a stretch (odometry distances, m) into runs placed alike.

        Returns ``(points, columns)`` pairs: ``columns`` holds ``lat_deg``/``lon_deg`` (and
        ``route_m``) for every point of the run, or is empty where no fix covers it, so that a
        ``road/profile`` message never carries a position for only some of its points.
        """
        n = len(distance_m)
        if self.fixes.received == 0 or n == 0:
            return [(slice(0, n), {})]
        placed = self.fixes.place(distance_m)
        on_earth = placed.placed
        on_route = on_earth & np.isfinite(placed.route_m)
        kind = on_earth.astype(int) + on_route
        edges = np.concatenate([[0], np.flatnonzero(np.diff(kind)) + 1, [n]])
        runs = []
        for a, b in zip(edges[:-1], edges[1:]):
            columns = {}
            if on_earth[a]:
                columns = {"lat_deg": placed.lat_deg[a:b], "lon_deg": placed.lon_deg[a:b]}
            if on_route[a]:
                columns["route_m"] = placed.route_m[a:b]
            runs.append((slice(int(a), int(b)), columns))
        return runs
