"""Where odometry distances are on the Earth: GPS fixes fused with the odometry distance.

Input: fixes (stamp s, WGS 84 latitude/longitude deg) and odometry (stamp s, distance along the
path m). A fix's odometry distance is the odometry interpolated at its stamp
(:func:`tie_fixes`); the fixes are then a position sampled as a function of distance, and a
distance is placed by one of :data:`METHODS`:

``raw``
    linear interpolation between the two fixes whose distances bracket it: carries each fix's
    full error (the default GPS model: about 3.6 m horizontal RMS).
``local``
    a local quadratic fit (LOESS, tricube weights) of east and north against distance over the
    fixes within ``window_m`` of it: position is a smooth function of distance along a road, so
    this removes the fixes' white error; the slowly wandering part (tens of seconds, hundreds of
    metres) stays, since no fit in distance can tell it from the road's own curvature.
``route``
    the fixes projected onto a known route polyline, their route distance fitted against the
    odometry distance by ``s_route = scale d + offset`` over the fixes within ``route_window_m``
    (:func:`road_id.fleet.placement.fit_placement`), the distance placed at that route
    distance on the polyline: no cross-track error (the vehicle drives the polyline), and the
    along-track error averaged over the window's correlation times. Where the fit is refused
    (too few fixes on the route, off it, beyond its ends) the point falls back to ``local``
    and gets no route distance.

Whatever the method, a distance is placed only between two consecutive fixes that bracket it,
with no outage between them: fixes more than ``gap_s`` apart, a fix the odometry does not cover
(no odometry within ``gap_s`` on both sides) or a pair whose distances differ by more than
:data:`MAX_SPEED_MPS` times their time apart (odometry reset) place nothing, and the smoothers
only use fixes connected to that pair without such a break and driven in the same direction.
Where the vehicle passed a distance more than once, the latest pass places it. The position is
that of the path at distance d (the track's lateral offset and the antenna's lever arm are not
applied: both are below the GPS error). Plain numpy; the node's buffers are in
:mod:`road_id.nodes.fix_track`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from road_id.errors import UserError
from road_id.fleet.placement import fit_placement
from road_id.model.route import EARTH_RADIUS_M, Route

METHODS = ("raw", "local", "route")
#: Faster than this between two fixes (m/s) is a jump of the odometry, not driving.
MAX_SPEED_MPS = 100.0
DEFAULT_WINDOW_M = 50.0  # half-width of the local fit, m (docs/fleet.md: measured choice)
DEFAULT_ROUTE_WINDOW_M = 5000.0  # fixes this far along (m) enter the route fit
DEFAULT_GAP_S = 3.0  # fixes further apart are an outage (as the node's fix_gap_s default)
_MIN_LOCAL_FIXES = 4  # a quadratic needs 3; one more so that it averages something


@dataclass(frozen=True)
class TiedFixes:
    """Fixes in stamp order with their odometry distance (m; NaN where odometry does not cover).

    ``along_m``, ``off_m``: each fix projected onto the route (distance along it and offset
    from it, m), when a caller has them already (the node locates each fix once); else None.
    """

    time_s: np.ndarray
    distance_m: np.ndarray
    lat_deg: np.ndarray
    lon_deg: np.ndarray
    along_m: np.ndarray | None = None
    off_m: np.ndarray | None = None


@dataclass(frozen=True)
class Positions:
    """Placed distances: WGS 84 deg and route distance (m); NaN where not placed."""

    lat_deg: np.ndarray
    lon_deg: np.ndarray
    route_m: np.ndarray

    @property
    def placed(self) -> np.ndarray:
        """Which distances got a latitude and longitude."""
        return np.isfinite(self.lat_deg) & np.isfinite(self.lon_deg)


def tie_fixes(
    fixes: np.ndarray, odometry: np.ndarray, gap_s: float, located: np.ndarray | None = None
) -> TiedFixes:
    """Tie fixes ``(n, 3)`` [stamp s, lat, lon] to odometry ``(m, 2)`` [stamp s, distance m].

    Both in any order; a fix gets the odometry interpolated at its stamp when odometry within
    ``gap_s`` lies on both sides of it, else NaN. ``located`` ``(n, 2)`` [along m, offset m]
    is the fixes' projection onto the route, row for row, if known.
    """
    fixes = np.asarray(fixes, dtype=float).reshape(-1, 3)
    order = np.argsort(fixes[:, 0], kind="stable")
    fixes = fixes[order]
    odom = np.asarray(odometry, dtype=float).reshape(-1, 2)
    odom = odom[np.argsort(odom[:, 0], kind="stable")]
    t = fixes[:, 0]
    s = np.full(t.size, np.nan)
    if len(odom):
        ot, od = odom[:, 0], odom[:, 1]
        hi = np.clip(np.searchsorted(ot, t, "left"), 0, ot.size - 1)
        lo = np.clip(np.searchsorted(ot, t, "right") - 1, 0, ot.size - 1)
        covered = (ot[lo] <= t) & (ot[hi] >= t) & (ot[hi] - ot[lo] <= gap_s)
        s[covered] = np.interp(t[covered], ot, od)
    if located is None:
        return TiedFixes(t, s, fixes[:, 1], fixes[:, 2])
    located = np.asarray(located, dtype=float).reshape(-1, 2)[order]
    return TiedFixes(t, s, fixes[:, 1], fixes[:, 2], located[:, 0], located[:, 1])


def _runs(tied: TiedFixes, gap_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Usable consecutive pairs, and a run id per fix: a run has no break and one direction.

    A pair that reverses the direction starts a new run at its second fix.
    """
    t, s = tied.time_s, tied.distance_m
    dt, ds = np.diff(t), np.diff(s)
    usable = (dt <= gap_s) & np.isfinite(ds) & (np.abs(ds) <= MAX_SPEED_MPS * dt)
    direction = np.sign(np.where(usable, ds, 0.0))
    # The direction each pair continues: that of the last moving pair since the last break
    # (0 right after a break; a standstill pair, ds 0, keeps the one before it).
    marks = np.where(~usable, 0.0, np.where(direction != 0, direction, np.nan))
    idx = np.where(np.isnan(marks), 0, np.arange(marks.size))
    filled = np.nan_to_num(marks[np.maximum.accumulate(idx)]) if marks.size else marks
    before = np.concatenate([[0.0], filled[:-1]])
    reversal = usable & (direction != 0) & (before != 0) & (direction != before)
    run = np.concatenate([[0], np.cumsum(~usable | reversal)])
    return usable, run


def _bracketing_pair(x: np.ndarray, tied: TiedFixes, usable: np.ndarray) -> np.ndarray:
    """Index of the latest usable pair whose distances bracket each x; -1 where none."""
    a, b = tied.distance_m[:-1], tied.distance_m[1:]
    lo, hi = np.fmin(a, b), np.fmax(a, b)
    cand = np.flatnonzero(usable & (lo <= x.max()) & (hi >= x.min()))
    out = np.full(x.size, -1)
    if cand.size:
        inside = (lo[cand][None, :] <= x[:, None]) & (x[:, None] <= hi[cand][None, :])
        last = cand.size - 1 - np.argmax(inside[:, ::-1], axis=1)
        out = np.where(inside.any(axis=1), cand[last], -1)
    return out


def _plane(lat: np.ndarray, lon: np.ndarray, origin: tuple[float, float]) -> np.ndarray:
    """East, north (m) about ``origin`` (equirectangular, as road_id.model.route)."""
    lat0, lon0 = origin
    east = EARTH_RADIUS_M * np.cos(np.radians(lat0)) * np.radians(lon - lon0)
    return np.column_stack([east, EARTH_RADIUS_M * np.radians(lat - lat0)])


def _from_plane(en: np.ndarray, origin: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
    lat0, lon0 = origin
    lat = lat0 + np.degrees(en[:, 1] / EARTH_RADIUS_M)
    lon = lon0 + np.degrees(en[:, 0] / (EARTH_RADIUS_M * np.cos(np.radians(lat0))))
    return lat, lon


def _raw(x: np.ndarray, pair: np.ndarray, tied: TiedFixes) -> tuple[np.ndarray, np.ndarray]:
    s, k = tied.distance_m, pair
    ds = s[k + 1] - s[k]
    w = np.divide(x - s[k], ds, out=np.ones_like(x), where=ds != 0)
    lat = tied.lat_deg[k] + w * (tied.lat_deg[k + 1] - tied.lat_deg[k])
    lon = tied.lon_deg[k] + w * (tied.lon_deg[k + 1] - tied.lon_deg[k])
    return lat, lon


def _local(
    x: np.ndarray, pair: np.ndarray, run: np.ndarray, tied: TiedFixes, window_m: float
) -> tuple[np.ndarray, np.ndarray]:
    """Local quadratic (tricube-weighted) fit of east/north against distance, at each x.

    Where fewer than :data:`_MIN_LOCAL_FIXES` fixes of the pair's run lie within the window,
    or they do not determine a quadratic, the raw interpolation stays.
    """
    lat, lon = _raw(x, pair, tied)
    s = tied.distance_m
    near = np.flatnonzero(np.isfinite(s) & (s > x.min() - window_m) & (s < x.max() + window_m))
    if near.size < _MIN_LOCAL_FIXES:
        return lat, lon
    origin = (float(tied.lat_deg[near[0]]), float(tied.lon_deg[near[0]]))
    en = _plane(tied.lat_deg[near], tied.lon_deg[near], origin)
    u = (s[near][None, :] - x[:, None]) / window_m
    same_run = run[near][None, :] == run[pair + 1][:, None]
    w = np.where(same_run & (np.abs(u) < 1.0), (1.0 - np.abs(u) ** 3) ** 3, 0.0)
    enough = np.count_nonzero(w > 0, axis=1) >= _MIN_LOCAL_FIXES
    if not enough.any():
        return lat, lon
    w, u = w[enough], u[enough]
    basis = np.stack([np.ones_like(u), u, u * u], axis=2)  # (q, n, 3)
    normal = np.einsum("qn,qni,qnj->qij", w, basis, basis)
    rhs = np.einsum("qn,qni,nc->qic", w, basis, en)
    ok = np.linalg.cond(normal) < 1e8  # e.g. every fix at one distance (standing still)
    if ok.any():
        fitted = np.linalg.solve(normal[ok], rhs[ok])[:, 0, :]
        idx = np.flatnonzero(enough)[ok]
        lat[idx], lon[idx] = _from_plane(fitted, origin)
    return lat, lon


def _route_fit(
    x: np.ndarray, members: np.ndarray, tied: TiedFixes, route: Route, window_m: float
) -> np.ndarray:
    """Route distance (m) of each x from the run's fixes; NaN where the fit is refused."""
    s = tied.distance_m
    near = members & (s >= x.min() - window_m) & (s <= x.max() + window_m)
    out = np.full(x.size, np.nan)
    try:
        place = fit_placement(s[near], tied.along_m[near], tied.off_m[near], route.name)
    except UserError:
        return out
    route_m = place.route_m(x)
    return np.where((route_m >= 0.0) & (route_m <= route.length_m), route_m, np.nan)


_CHUNK = 512  # distances placed at once: memory (chunk x fixes near them)


def positions_at(
    distance_m: np.ndarray,
    tied: TiedFixes,
    *,
    gap_s: float,
    method: str = "local",
    window_m: float = DEFAULT_WINDOW_M,
    route: Route | None = None,
    route_window_m: float = DEFAULT_ROUTE_WINDOW_M,
) -> Positions:
    """Place odometry distances (m) with ``method`` (module docstring); NaN where not placed.

    ``route`` is needed by ``route``; with another method it still gives the route distance of
    the placed positions (their nearest point on it). Raises ValueError for an unknown method,
    ``route`` without a route, or a window that is not > 0.
    """
    if method not in METHODS:
        raise ValueError(f"position method {method!r} not one of {list(METHODS)}")
    if method == "route" and route is None:
        raise ValueError("position method 'route' needs a route")
    if not (window_m > 0 and route_window_m > 0):
        raise ValueError("position windows must be > 0 m")
    x = np.atleast_1d(np.asarray(distance_m, dtype=float))
    lat, lon, route_m = (np.full(x.size, np.nan) for _ in range(3))
    if tied.time_s.size < 2 or x.size == 0:
        return Positions(lat, lon, route_m)
    if method == "route" and tied.along_m is None:
        along, off = route.locate(tied.lat_deg, tied.lon_deg)
        tied = TiedFixes(tied.time_s, tied.distance_m, tied.lat_deg, tied.lon_deg, along, off)
    usable, run = _runs(tied, gap_s)
    order = np.argsort(x, kind="stable")  # chunks of nearby distances share their fixes
    for lo in range(0, x.size, _CHUNK):
        idx = order[lo : lo + _CHUNK]
        idx = idx[np.isfinite(x[idx])]
        if idx.size == 0:
            continue
        pair = _bracketing_pair(x[idx], tied, usable)
        at, ps = idx[pair >= 0], pair[pair >= 0]
        if at.size == 0:
            continue
        if method == "raw":
            lat[at], lon[at] = _raw(x[at], ps, tied)
        else:
            lat[at], lon[at] = _local(x[at], ps, run, tied, window_m)
        if route is None:
            continue
        if method == "route":
            for r in np.unique(run[ps + 1]):
                q = run[ps + 1] == r
                route_m[at[q]] = _route_fit(x[at[q]], run == r, tied, route, route_window_m)
        else:
            route_m[at] = route.locate(lat[at], lon[at])[0]
    if method == "route":
        snapped = np.isfinite(route_m)
        lat[snapped], lon[snapped] = route.position_at(route_m[snapped])
    return Positions(lat, lon, route_m)


def drive_positions(
    fix_time_s: np.ndarray,
    fix_lat_deg: np.ndarray,
    fix_lon_deg: np.ndarray,
    time_s: np.ndarray,
    odometry_m: np.ndarray,
    distance_m: np.ndarray,
    *,
    route: Route | None = None,
    gap_s: float = DEFAULT_GAP_S,
) -> Positions:
    """Place a recorded drive's profile distances (m) from its fixes, offline.

    ``time_s``, ``odometry_m``: the measurement samples' times (s, the fixes' clock) and
    odometry distances (m, the frame of ``distance_m``). Every fix is known, so the fits see
    both sides of each distance: ``route`` when a route is given, else ``local``.
    """
    fixes = np.column_stack([fix_time_s, fix_lat_deg, fix_lon_deg])
    tied = tie_fixes(fixes, np.column_stack([time_s, odometry_m]), gap_s)
    return positions_at(
        distance_m, tied, gap_s=gap_s, method="local" if route is None else "route", route=route
    )
