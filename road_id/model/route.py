"""A route on the Earth: a polyline of WGS 84 positions; distance along it <-> latitude/longitude.

Geometry is worked in a local tangent plane (east, north in m) about the route's mean latitude
and longitude: the equirectangular projection ``east = R cos(lat0) dlon``, ``north = R dlat``
with R the WGS 84 mean radius. Over a route of tens of km its distances differ from the geodesic
ones by less than 1e-4 relative (meridian convergence and the ellipsoid's flattening), far below
a GPS receiver's error; longer routes should be split (docs/fleet.md section 1).

Distances along the route (m) run from 0 at its first vertex to :attr:`Route.length_m` at the
last one. A vehicle driving the route forward has its odometry distance grow with route distance.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

EARTH_RADIUS_M = 6_371_008.8  # WGS 84 mean radius (IUGG R1)


@dataclass(frozen=True)
class Route:
    """A route through the vertices ``lat_deg``, ``lon_deg`` (WGS 84 degrees), in driving order."""

    lat_deg: np.ndarray
    lon_deg: np.ndarray
    name: str = "route"
    _plane: tuple[np.ndarray, np.ndarray] = field(init=False, repr=False, compare=False)
    _s: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        lat = np.asarray(self.lat_deg, dtype=float)
        lon = np.asarray(self.lon_deg, dtype=float)
        if lat.ndim != 1 or lat.shape != lon.shape or lat.size < 2:
            raise ValueError("a route needs at least two vertices of latitude and longitude")
        if not (np.all(np.isfinite(lat)) and np.all(np.isfinite(lon))):
            raise ValueError("route vertices must be finite numbers")
        if np.any(np.abs(lat) > 90) or np.any(np.abs(lon) > 180):
            raise ValueError("route latitude must be within +-90 deg and longitude within +-180")
        object.__setattr__(self, "lat_deg", lat)
        object.__setattr__(self, "lon_deg", lon)
        east, north = self.to_plane(lat, lon)
        step = np.hypot(np.diff(east), np.diff(north))
        keep = np.concatenate([[True], step > 1e-6])  # repeated vertices add nothing
        east, north = east[keep], north[keep]
        if east.size < 2:
            raise ValueError("a route needs at least two distinct vertices")
        object.__setattr__(self, "lat_deg", lat[keep])
        object.__setattr__(self, "lon_deg", lon[keep])
        object.__setattr__(self, "_plane", (east, north))
        s = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(east), np.diff(north)))])
        object.__setattr__(self, "_s", s)

    # ------------------------------------------------------------------ projection
    @property
    def origin_deg(self) -> tuple[float, float]:
        """Latitude and longitude (deg) of the tangent plane's origin: the vertices' mean."""
        return float(np.mean(self.lat_deg)), float(np.mean(self.lon_deg))

    def to_plane(self, lat_deg: np.ndarray, lon_deg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """East and north (m) of positions in the route's tangent plane."""
        lat0, lon0 = self.origin_deg
        lat = np.radians(np.asarray(lat_deg, dtype=float) - lat0)
        lon = np.radians(np.asarray(lon_deg, dtype=float) - lon0)
        return EARTH_RADIUS_M * np.cos(np.radians(lat0)) * lon, EARTH_RADIUS_M * lat

    def from_plane(self, east_m: np.ndarray, north_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Latitude and longitude (deg) of tangent-plane points (m)."""
        lat0, lon0 = self.origin_deg
        lat = lat0 + np.degrees(np.asarray(north_m, dtype=float) / EARTH_RADIUS_M)
        lon = lon0 + np.degrees(
            np.asarray(east_m, dtype=float) / (EARTH_RADIUS_M * np.cos(np.radians(lat0)))
        )
        return lat, lon

    # ------------------------------------------------------------------ along the route
    @property
    def length_m(self) -> float:
        """Length (m) of the route."""
        return float(self._s[-1])

    @property
    def vertex_distance_m(self) -> np.ndarray:
        """Distance along the route (m) of each vertex."""
        return self._s.copy()

    def plane_at(self, distance_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """East and north (m) at distances along the route (clipped to its ends)."""
        s = np.clip(np.asarray(distance_m, dtype=float), 0.0, self.length_m)
        east, north = self._plane
        return np.interp(s, self._s, east), np.interp(s, self._s, north)

    def position_at(self, distance_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Latitude and longitude (deg) at distances along the route (m, clipped to its ends)."""
        return self.from_plane(*self.plane_at(distance_m))

    def heading_at(self, distance_m: np.ndarray) -> np.ndarray:
        """Direction of travel (rad, ENU: 0 east, counter-clockwise) at route distances (m)."""
        east, north = self._plane
        seg = np.clip(
            np.searchsorted(self._s, np.asarray(distance_m, dtype=float), "right") - 1,
            0,
            self._s.size - 2,
        )
        return np.arctan2(north[seg + 1] - north[seg], east[seg + 1] - east[seg])

    def locate(self, lat_deg: np.ndarray, lon_deg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Nearest point of the route to each position: its distance along (m) and the offset (m).

        The offset is the distance from the position to the route (m, >= 0).
        """
        pe, pn = self.to_plane(np.atleast_1d(lat_deg), np.atleast_1d(lon_deg))
        east, north = self._plane
        ax, ay = east[:-1], north[:-1]
        dx, dy = np.diff(east), np.diff(north)
        seg_len2 = dx**2 + dy**2
        best_s = np.empty(pe.size)
        best_d = np.full(pe.size, np.inf)
        # Chunked over positions so memory stays (chunk x vertices).
        for lo in range(0, pe.size, 2048):
            px, py = pe[lo : lo + 2048, None], pn[lo : lo + 2048, None]
            t = np.clip(((px - ax) * dx + (py - ay) * dy) / seg_len2, 0.0, 1.0)
            d2 = (ax + t * dx - px) ** 2 + (ay + t * dy - py) ** 2
            k = np.argmin(d2, axis=1)
            rows = np.arange(k.size)
            best_d[lo : lo + 2048] = np.sqrt(d2[rows, k])
            best_s[lo : lo + 2048] = self._s[k] + t[rows, k] * np.sqrt(seg_len2[k])
        return best_s, best_d

    def stretch(self, start_m: float, end_m: float) -> tuple[np.ndarray, np.ndarray]:
        """Latitudes and longitudes (deg) of the polyline from ``start_m`` to ``end_m`` along it.

        Both ends and every route vertex between them, in driving order.
        """
        inner = self._s[(self._s > start_m) & (self._s < end_m)]
        return self.position_at(np.concatenate([[start_m], inner, [end_m]]))


def stations(route: Route, spacing_m: float = 100.0) -> np.ndarray:
    """Start distances (m) of the fixed stations along the route: every ``spacing_m`` from 0.

    A station covers ``[k spacing, (k + 1) spacing)``; the last partial stretch is not a station.
    """
    if not spacing_m > 0:
        raise ValueError(f"station spacing must be > 0 m, got {spacing_m}")
    return spacing_m * np.arange(int(np.floor(route.length_m / spacing_m + 1e-9)))


# --------------------------------------------------------------------------- GPS fixes
@dataclass(frozen=True)
class GpsModel:
    """A consumer GNSS receiver: fixes at ``rate_hz`` with a slowly wandering horizontal error.

    The error per axis (east, north) is a first-order Gauss-Markov process of standard deviation
    ``sigma_m`` and correlation time ``tau_s`` (multipath and atmosphere drift over tens of
    seconds) plus white noise ``white_m`` per fix; 2.5 m, 30 s and 0.5 m are typical of a
    car's receiver under open sky (about 3.5 m horizontal RMS).
    """

    rate_hz: float = 10.0
    sigma_m: float = 2.5
    tau_s: float = 30.0
    white_m: float = 0.5

    @property
    def horizontal_rms_m(self) -> float:
        """Expected horizontal RMS error (m) of one fix."""
        return float(np.sqrt(2.0 * (self.sigma_m**2 + self.white_m**2)))


def gps_fixes(
    route: Route, time_s: np.ndarray, distance_m: np.ndarray, model: GpsModel, seed: int | None = 0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Noisy fixes of a vehicle at route distance ``distance_m`` (m) at times ``time_s`` (s).

    Returns the fix times (s, every ``1 / rate_hz`` from the first time) and their latitude and
    longitude (deg).
    """
    if not model.rate_hz > 0:
        raise ValueError(f"GPS rate must be > 0 Hz, got {model.rate_hz}")
    t = np.asarray(time_s, dtype=float)
    fix_t = np.arange(t[0], t[-1] + 1e-9, 1.0 / model.rate_hz)
    s = np.interp(fix_t, t, np.asarray(distance_m, dtype=float))
    east, north = route.plane_at(s)
    rng = np.random.default_rng(None if seed is None else seed + 104_729)
    rho = float(np.exp(-1.0 / (model.rate_hz * model.tau_s))) if model.tau_s > 0 else 0.0
    drift = np.empty((fix_t.size, 2))
    drift[0] = rng.standard_normal(2) * model.sigma_m
    innovation = model.sigma_m * np.sqrt(1.0 - rho**2)
    for k in range(1, fix_t.size):
        drift[k] = rho * drift[k - 1] + innovation * rng.standard_normal(2)
    error = drift + model.white_m * rng.standard_normal(drift.shape)
    lat, lon = route.from_plane(east + error[:, 0], north + error[:, 1])
    return fix_t, lat, lon
