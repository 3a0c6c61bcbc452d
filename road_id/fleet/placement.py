"""Placing a drive on a route: its odometry distance -> distance along the route, from GPS fixes.

The front axle's odometry distance ``d`` (m, 0 at the first sample, the integral of the speed)
and the route distance ``s`` of the GPS fixes are tied by ``s = scale d + offset``: the offset
is where the drive starts on the route, the scale absorbs an odometer's error (tyre radius).
Both are fitted to the fixes projected onto the route, robustly (fixes further than
``MAX_OFF_ROUTE_M`` from the route are dropped, then residuals beyond 3 sigma, twice). The GPS
error wanders slowly (tens of seconds), so the fit averages only over the number of correlation
times in the drive: over 200 s drives its RMS error along the drive is about two thirds of a
fix's along-route error (1.6 m against 2.5 m, 40 simulated drives; ``test/fleet/test_route.py``
asserts less than 0.8), larger at the drive's two ends.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from road_id.errors import UserError
from road_id.io.drives import Fixes
from road_id.model.route import Route

MAX_OFF_ROUTE_M = 30.0  # a fix this far from the route is not on it (another road, multipath)
MIN_ON_ROUTE_FRACTION = 0.8
MIN_FIXES = 10
MAX_SCALE_ERROR = 0.05  # odometer scale outside 1 +- 5 %: the speed signal is wrong


@dataclass(frozen=True)
class Placement:
    """``route_m = scale * odometry_m + offset_m``; residual RMS (m) of the fixes used."""

    scale: float
    offset_m: float
    residual_rms_m: float
    n_fixes: int
    by_gps: bool

    def route_m(self, odometry_m: np.ndarray | float) -> np.ndarray:
        """Route distance (m) of odometry distances (m)."""
        return self.scale * np.asarray(odometry_m, dtype=float) + self.offset_m


def place_by_distance(start_m: float = 0.0) -> Placement:
    """Place a drive without position, assumed to start at route distance ``start_m``."""
    return Placement(
        scale=1.0, offset_m=float(start_m), residual_rms_m=float("nan"), n_fixes=0, by_gps=False
    )


def place_on_route(
    fixes: Fixes, time_s: np.ndarray, odometry_m: np.ndarray, route: Route
) -> Placement:
    """Fit the drive's placement on ``route`` to its GPS fixes; UserError when it is not on it.

    ``time_s`` and ``odometry_m`` are the measurement samples' times (s) and front-axle odometry
    distances (m); fixes outside the measurement times are ignored.
    """
    t = np.asarray(time_s, dtype=float)
    inside = (fixes.time_s >= t[0]) & (fixes.time_s <= t[-1])
    if np.count_nonzero(inside) < MIN_FIXES:
        raise UserError(
            f"only {np.count_nonzero(inside)} GPS fixes during the drive (need {MIN_FIXES})"
        )
    s_fix, off = route.locate(fixes.lat_deg[inside], fixes.lon_deg[inside])
    d_fix = np.interp(fixes.time_s[inside], t, np.asarray(odometry_m, dtype=float))
    return fit_placement(d_fix, s_fix, off, route.name)


def fit_placement(
    d_fix: np.ndarray, s_fix: np.ndarray, off_m: np.ndarray, route_name: str
) -> Placement:
    """Fit ``s = scale d + offset`` to fixes already projected onto the route (module docstring).

    ``d_fix``: the fixes' odometry distances (m); ``s_fix``, ``off_m``: their distance along the
    route and offset from it (m, :meth:`road_id.model.route.Route.locate`). UserError when the
    fixes are too few, mostly off the route, against its direction or disagree in scale.
    """
    if d_fix.size < MIN_FIXES:
        raise UserError(f"only {d_fix.size} GPS fixes during the drive (need {MIN_FIXES})")
    on = off_m <= MAX_OFF_ROUTE_M
    if np.mean(on) < MIN_ON_ROUTE_FRACTION:
        raise UserError(
            f"the drive is not on route {route_name}: {100 * (1 - np.mean(on)):.0f} % "
            f"of its GPS fixes are more than {MAX_OFF_ROUTE_M:g} m from it "
            f"(median {np.median(off_m):.0f} m)"
        )
    keep = on.copy()
    for _ in range(3):
        scale, offset = np.polyfit(d_fix[keep], s_fix[keep], 1)
        resid = s_fix - (scale * d_fix + offset)
        sigma = float(np.sqrt(np.mean(resid[keep] ** 2)))
        new = on & (np.abs(resid) <= max(3.0 * sigma, 1.0))
        if np.array_equal(new, keep) or np.count_nonzero(new) < MIN_FIXES:
            break
        keep = new
    if scale < 0:
        raise UserError(
            f"the drive goes against the direction of route {route_name} "
            "(reverse passes are not supported yet)"
        )
    if abs(scale - 1.0) > MAX_SCALE_ERROR:
        raise UserError(
            f"odometry and GPS disagree by {100 * abs(scale - 1):.1f} % in distance "
            "(check the speed signal's units)"
        )
    return Placement(
        scale=float(scale),
        offset_m=float(offset),
        residual_rms_m=sigma,
        n_fixes=int(np.count_nonzero(keep)),
        by_gps=True,
    )
