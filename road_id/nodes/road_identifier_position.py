"""The ``road_identifier`` node's optional ``fix``: roughness segments placed on the Earth.

A mixin of :class:`road_id.nodes.road_identifier.RoadIdentifier`. With odometry (``speed_kmh``
0, the default) the node subscribes to ``fix`` (sensor_msgs/NavSatFix, REP 145 style, see
:mod:`msg_adapters.navsatfix`); each fix is tied to the odometry distance at its stamp
(:class:`road_id.nodes.fix_track.FixTrack`) and each ``road/roughness`` segment gets
``start_lat_deg``/``start_lon_deg`` and ``end_lat_deg``/``end_lon_deg`` where fixes cover that
end: never across an outage of more than ``fix_gap_s``. With a fixed speed there is no odometry
distance to tie fixes to, and no subscription.
"""

from __future__ import annotations

import math

from sensor_msgs.msg import NavSatFix

from msg_adapters.navsatfix import fixes_from_msgs
from road_id.nodes.fix_track import FixTrack


class IdentifierPosition:
    """The ``fix`` subscription and segment coordinates for the road identifier node."""

    def _setup_position(self, qos) -> None:
        self.fixes = FixTrack(float(self.p["fix_gap_s"]))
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
        """``start_lat_deg`` ... ``end_lon_deg`` of the ends that fixes cover (may be empty)."""
        lat, lon = self.fixes.position_at([start_m, end_m])
        out: dict[str, float] = {}
        for i, end in enumerate(("start", "end")):
            if math.isfinite(lat[i]) and math.isfinite(lon[i]):
                out[f"{end}_lat_deg"], out[f"{end}_lon_deg"] = float(lat[i]), float(lon[i])
        return out
