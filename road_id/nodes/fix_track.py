"""Where on the Earth an odometry distance was: recent GPS fixes tied to the odometry.

The ``road_identifier`` node keeps the fixes of the last :data:`KEEP_S` seconds (stamp s,
latitude and longitude in WGS 84 degrees) and the odometry of the same span (stamp s, distance
along the path in the odom frame, m). A fix's distance is the odometry interpolated at its
stamp, worked out when a position is asked for, so fixes and odometry may arrive in any order.

A distance is placed between the two consecutive fixes whose distances bracket it, linearly
(a few metres apart at 10 Hz: the Earth's curvature is far below the fixes' noise). Never across
a GPS outage: two fixes more than ``gap_s`` apart, or a fix whose stamp the odometry does not
cover (no odometry within ``gap_s`` on both sides), place nothing. A pair whose distances differ
by more than :data:`MAX_SPEED_MPS` times their time apart (odometry reset) places nothing either.
"""

from __future__ import annotations

import threading
from collections import deque

import numpy as np

#: How long fixes and odometry are kept (s): a segment's start must still be covered at its end.
KEEP_S = 300.0
#: Faster than this between two fixes (m/s) is a jump of the odometry, not driving.
MAX_SPEED_MPS = 100.0


class FixTrack:
    """Recent fixes and odometry; :meth:`position_at` turns odometry distances into lat/lon."""

    def __init__(self, gap_s: float = 3.0, keep_s: float = KEEP_S) -> None:
        self.gap_s = float(gap_s)
        self.keep_s = float(keep_s)
        self._fixes: deque[tuple[float, float, float]] = deque()
        self._odom: deque[tuple[float, float]] = deque()
        self.received = 0
        self._lock = threading.Lock()  # fixes arrive on the executor, lookups on the worker

    @property
    def newest_fix_s(self) -> float | None:
        """Stamp (s) of the newest fix, or None before the first."""
        return self._fixes[-1][0] if self._fixes else None

    def add_fix(self, t_s: float, lat_deg: float, lon_deg: float) -> None:
        """Keep a fix (stamp s, WGS 84 deg); non-finite ones are ignored."""
        if not (np.isfinite(t_s) and np.isfinite(lat_deg) and np.isfinite(lon_deg)):
            return
        with self._lock:
            self.received += 1
            self._fixes.append((float(t_s), float(lat_deg), float(lon_deg)))
            self._prune(self._fixes, t_s)

    def add_odometry(self, t_s: float, distance_m: float) -> None:
        """Keep an odometry sample (stamp s, distance m)."""
        if np.isfinite(t_s) and np.isfinite(distance_m):
            with self._lock:
                self._odom.append((float(t_s), float(distance_m)))
                self._prune(self._odom, t_s)

    def _prune(self, history: deque, newest_s: float) -> None:
        while history and history[0][0] < newest_s - self.keep_s:
            history.popleft()

    def _fix_distances(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Return the fixes in stamp order with their odometry distance (NaN: not covered)."""
        with self._lock:
            fixes = np.array(sorted(self._fixes)).reshape(-1, 3)
            odom = np.array(sorted(self._odom)).reshape(-1, 2)
        t = fixes[:, 0]
        s = np.full(t.size, np.nan)
        if len(odom) >= 1:
            ot, od = odom[:, 0], odom[:, 1]
            hi = np.clip(np.searchsorted(ot, t, "left"), 0, ot.size - 1)
            lo = np.clip(np.searchsorted(ot, t, "right") - 1, 0, ot.size - 1)
            covered = (ot[lo] <= t) & (ot[hi] >= t) & (ot[hi] - ot[lo] <= self.gap_s)
            s[covered] = np.interp(t[covered], ot, od)
        return t, s, fixes[:, 1], fixes[:, 2]

    def position_at(self, distance_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Latitude and longitude (deg) at odometry distances (m); NaN where fixes do not cover.

        Where the vehicle passed a distance more than once, the latest pass places it.
        """
        d = np.atleast_1d(np.asarray(distance_m, dtype=float))
        lat = np.full(d.size, np.nan)
        lon = np.full(d.size, np.nan)
        if len(self._fixes) < 2:
            return lat, lon
        t, s, flat, flon = self._fix_distances()
        dt, ds = np.diff(t), np.diff(s)
        usable = (dt <= self.gap_s) & np.isfinite(ds) & (np.abs(ds) <= MAX_SPEED_MPS * dt)
        a, b = s[:-1], s[1:]
        for i, x in enumerate(d):
            pairs = np.flatnonzero(usable & (np.fmin(a, b) <= x) & (x <= np.fmax(a, b)))
            if pairs.size == 0:
                continue
            k = pairs[-1]
            w = (x - a[k]) / ds[k] if ds[k] != 0 else 1.0
            lat[i] = flat[k] + w * (flat[k + 1] - flat[k])
            lon[i] = flon[k] + w * (flon[k + 1] - flon[k])
        return lat, lon
