"""Where on the Earth an odometry distance was: recent GPS fixes tied to the odometry.

The ``road_identifier`` node keeps the fixes of the last :data:`KEEP_S` seconds (stamp s,
latitude and longitude in WGS 84 degrees) and the odometry of the same span (stamp s, distance
along the path in the odom frame, m). A fix's distance is the odometry interpolated at its
stamp, worked out when a position is asked for, so fixes and odometry may arrive in any order.
Distances are then placed by :func:`road_id.fleet.positions.positions_at`: ``raw`` (between the
two fixes around it), ``local`` (a local fit over the fixes within ``window_m``: the fixes'
white error removed) or ``route`` (snapped onto a known route, its route distance fitted to the
odometry). Never across a GPS outage: two fixes more than ``gap_s`` apart, a fix the odometry
does not cover, or an odometry jump place nothing in between, and the fits use no fix beyond
such a break. With a route, each fix is projected onto it once, when it arrives.
"""

from __future__ import annotations

import threading

import numpy as np

from road_id.fleet.positions import (
    DEFAULT_WINDOW_M,
    MAX_SPEED_MPS,
    Positions,
    positions_at,
    tie_fixes,
)
from road_id.model.route import Route

#: How long fixes and odometry are kept (s): a segment's start must still be covered at its end.
KEEP_S = 300.0

__all__ = ["KEEP_S", "MAX_SPEED_MPS", "FixTrack"]


class FixTrack:
    """Recent fixes and odometry; :meth:`place` turns odometry distances into positions."""

    def __init__(
        self,
        gap_s: float = 3.0,
        keep_s: float = KEEP_S,
        *,
        method: str = "local",
        window_m: float = DEFAULT_WINDOW_M,
        route: Route | None = None,
    ) -> None:
        self.gap_s = float(gap_s)
        self.keep_s = float(keep_s)
        self.method = method
        self.window_m = float(window_m)
        self.route = route
        positions_at(
            [], tie_fixes([], [], 1.0), gap_s=1.0, method=method, window_m=window_m, route=route
        )  # refuses a bad method or window now, not at the first fix
        # Rows arrive one by one (lists, cheap to append) and join the arrays at each lookup,
        # so a lookup converts only what came since the last one.
        width = 5 if route is not None else 3  # [stamp, lat, lon(, along, offset)]
        self._fixes = _History(width, self.keep_s)
        self._odom = _History(2, self.keep_s)
        self.received = 0
        self.newest_fix_s: float | None = None  # stamp (s) of the newest fix, None before any
        self._lock = threading.Lock()  # fixes arrive on the executor, lookups on the worker

    def add_fix(self, t_s: float, lat_deg: float, lon_deg: float) -> None:
        """Keep a fix (stamp s, WGS 84 deg); non-finite ones are ignored."""
        if not (np.isfinite(t_s) and np.isfinite(lat_deg) and np.isfinite(lon_deg)):
            return
        row: tuple[float, ...] = (float(t_s), float(lat_deg), float(lon_deg))
        if self.route is not None:
            along, off = self.route.locate(lat_deg, lon_deg)
            row += (float(along[0]), float(off[0]))
        with self._lock:
            self.received += 1
            self._fixes.append(row)
            self.newest_fix_s = float(t_s)

    def add_odometry(self, t_s: float, distance_m: float) -> None:
        """Keep an odometry sample (stamp s, distance m)."""
        if np.isfinite(t_s) and np.isfinite(distance_m):
            with self._lock:
                self._odom.append((float(t_s), float(distance_m)))

    def place(self, distance_m: np.ndarray) -> Positions:
        """Positions (WGS 84 deg, route distance m) of odometry distances (m); NaN: not placed.

        Where the vehicle passed a distance more than once, the latest pass places it.
        """
        with self._lock:
            fixes, odom = self._fixes.rows(), self._odom.rows()
        tied = tie_fixes(
            fixes[:, :3], odom, self.gap_s, fixes[:, 3:] if self.route is not None else None
        )
        return positions_at(
            distance_m,
            tied,
            gap_s=self.gap_s,
            method=self.method,
            window_m=self.window_m,
            route=self.route,
        )

    def position_at(self, distance_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Latitude and longitude (deg) at odometry distances (m); NaN where fixes do not cover."""
        placed = self.place(distance_m)
        return placed.lat_deg, placed.lon_deg


class _History:
    """Rows [stamp s, ...] of the last ``keep_s`` seconds: an array plus the rows since."""

    def __init__(self, width: int, keep_s: float) -> None:
        self.keep_s = keep_s
        self.array = np.empty((0, width))
        self.pending: list[tuple[float, ...]] = []

    def append(self, row: tuple[float, ...]) -> None:
        """Keep a row; fold the pending rows in now and then, so memory stays bounded."""
        self.pending.append(row)
        if len(self.pending) >= 4096:  # no lookup for a while (e.g. standing still)
            self.rows()

    def rows(self) -> np.ndarray:
        """Return every row kept (arrival order), the older than ``keep_s`` dropped first."""
        if self.pending:
            self.array = np.concatenate([self.array, np.array(self.pending, dtype=float)])
            self.pending = []
            newest = float(np.max(self.array[:, 0]))
            self.array = self.array[self.array[:, 0] >= newest - self.keep_s]
        return self.array
